"""Worker processes that end with the process that started them: import this module to arm the importing process.

A killed exporter or ``lerobot-dcrl-rl`` must not leave its workers running for seconds or minutes. Importing
this module, and calling ``die_with_parent``, asks the kernel (Linux ``prctl(PR_SET_PDEATHSIG)``) to send the
process SIGKILL when its parent dies. Both tools start their workers from multiprocessing's forkserver with this
module first in its preload list: the forkserver, whose parent is the tool, is then armed before it imports
anything heavy (seconds of torch, LeRobot and the simulators, in which it could not notice its parent's death);
each worker, whose parent is the forkserver, calls ``die_with_parent`` first thing (arming is not inherited
across fork), so the chain ends them all. The tool must start its forkserver from its main thread (the signal
follows the parent thread). Elsewhere than Linux this is a no-op.

This is a top-level module that imports only the standard library: importing anything of ``lerobot_dcrl`` would
first import that whole package. Only forkserver preload lists and worker processes import it; a tool's own
process never does (it would arm itself).
"""

import ctypes
import signal
import sys

PR_SET_PDEATHSIG = 1  # from <linux/prctl.h>


def die_with_parent(signum: int = signal.SIGKILL) -> None:
    """Arm this process to get ``signum`` (SIGKILL: to end at once) when its parent dies; call it first thing in a
    worker process."""
    if not sys.platform.startswith("linux"):
        return
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(PR_SET_PDEATHSIG, signum) != 0:
        raise OSError(ctypes.get_errno(), "prctl(PR_SET_PDEATHSIG) failed")


def _close_and_exit(signum, frame) -> None:
    signal.alarm(10)  # closing must not hang it: SIGALRM's default action ends it in 10 s at the latest
    raise SystemExit(128 + signum)


def close_with_parent() -> None:
    """Arm a worker to close its envs and exit when its parent dies: SIGTERM raises SystemExit in it, so that its
    ``finally`` closes the envs. For envs that own processes of their own (a VizDoom game runs its own binary,
    which a SIGKILLed worker would leave running, orphaned, with its memory); within 10 s whatever happens."""
    signal.signal(signal.SIGTERM, _close_and_exit)
    die_with_parent(signal.SIGTERM)


die_with_parent()
