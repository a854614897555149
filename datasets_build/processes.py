"""The exporter's worker processes end with the process that started them.

A killed exporter must not leave its workers rolling out for seconds or minutes: each worker asks
the kernel (Linux ``prctl(PR_SET_PDEATHSIG)``) to be sent SIGKILL when its parent dies. Workers started from
multiprocessing's forkserver have the forkserver as parent, which exits as soon as the process that started
it is gone (``forkserver_preload`` makes sure of that even while it imports), so the chain ends them all.
Elsewhere this is a no-op (workers then end at their next message). This module imports nothing of the
project's, so a forkserver can import it first and fast. (The RL workers of ``lerobot_dcrl.rl.envs`` end
when their pipe to the main process closes: they watch it while they build their envs and read it after.)
"""

import ctypes
import signal
import sys

PR_SET_PDEATHSIG = 1  # from <linux/prctl.h>


def die_with_parent() -> None:
    """Call first thing in a worker process."""
    if not sys.platform.startswith("linux"):
        return
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL) != 0:
        raise OSError(ctypes.get_errno(), "prctl(PR_SET_PDEATHSIG) failed")
