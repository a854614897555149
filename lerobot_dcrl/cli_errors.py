"""Bad input on the command line gets one line and exit code 2, as argparse gives: ``prog: error: <message>``.

The project's own checks raise ``ValueError``, ``FileExistsError``, ``FileNotFoundError`` or ``RuntimeError``
with a message that names the problem. On the command line that message, not a traceback, is what the user
should see. An exception counts as such a check when it was raised in this project's code (its innermost
frame is under ``lerobot_dcrl/`` or ``datasets_build/``), alone or as the cause of another (draccus wraps a
config's ``__post_init__`` error in a ``ParsingError``). Anything else (a bug, a library's own error) keeps
its full traceback.

- The project's commands wrap their ``main`` in ``one_line_errors``.
- LeRobot's commands (``lerobot-train``, ``lerobot-eval``) import the plugin before they parse their
  arguments, whatever the policy and env. Importing it changes nothing of the process; when one of the plugin's
  configs (``dcrl`` policy, ``dcrl_metaworld``, ``dcrl_maze``) is built under such a command, ``arm`` installs
  ``excepthook``, so an error of a ``dcrl`` config or policy reads the same there. Other uncaught exceptions go
  to the previous hook, unchanged.
"""

import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

USER_ERRORS = (ValueError, FileExistsError, FileNotFoundError, RuntimeError)
_PROJECT_DIRS = tuple(str(Path(__file__).resolve().parent.parent / name) + os.sep for name in ("lerobot_dcrl", "datasets_build", "benchmarks", "scripts", "tools"))  # fmt: skip


def _raised_here(error: BaseException) -> bool:
    tb = error.__traceback__
    if tb is None:
        return False
    while tb.tb_next is not None:
        tb = tb.tb_next
    return os.path.abspath(tb.tb_frame.f_code.co_filename).startswith(_PROJECT_DIRS)


def project_error(error: BaseException | None) -> BaseException | None:
    """The first exception in ``error``'s chain raised by one of this project's input checks (None if none)."""
    seen = set()
    while error is not None and id(error) not in seen:
        seen.add(id(error))
        if isinstance(error, USER_ERRORS) and _raised_here(error):
            return error
        error = error.__cause__ or error.__context__
    return None


def one_line(prog: str, error: BaseException) -> str:
    message = " ".join(str(error).split()) or type(error).__name__
    return f"{prog}: error: {message}"


@contextmanager
def one_line_errors(prog: str) -> Iterator[None]:
    """Turn the project's input errors raised in the block into ``prog: error: ...`` and exit code 2."""
    try:
        yield
    except Exception as error:
        ours = project_error(error)
        if ours is None:
            raise
        print(one_line(prog, ours), file=sys.stderr)
        raise SystemExit(2) from None


_LEROBOT_COMMAND: str | None = None  # the LeRobot command this process runs (set by install_excepthook)


@contextmanager
def policy_config_checks() -> Iterator[None]:
    """Around a policy config's ``__post_init__`` checks. ``lerobot-train --policy.type=dcrl`` decodes the policy
    as an optional choice type, and draccus then replaces the error of a failing ``__post_init__`` by
    ``Couldn't instantiate class DcrlConfig using the given arguments``, dropping its message; under LeRobot's
    commands the error therefore ends the process here with its one line and exit code 2, as the excepthook
    would. Elsewhere (the plugin's own commands, library use, tests) it is raised as usual."""
    try:
        yield
    except USER_ERRORS as error:
        if _LEROBOT_COMMAND is None or project_error(error) is None:
            raise
        print(one_line(_LEROBOT_COMMAND, error), file=sys.stderr)
        sys.stderr.flush()
        os._exit(2)


def damaged_dataset_file(error: BaseException, argv: list[str]) -> str | None:
    """For a dcrl run's dataset that pyarrow cannot read (a truncated or damaged parquet file: ``datasets`` then
    ends ``lerobot-train`` in two tracebacks that name no file): the one line naming the file, found by reading
    the footer of each parquet file under the run's ``--dataset.root``; None for any other error."""
    chain, seen = [], set()
    while error is not None and id(error) not in seen:
        seen.add(id(error))
        chain.append(error)
        error = error.__cause__ or error.__context__
    if not any(type(e).__module__.startswith(("pyarrow", "datasets")) for e in chain):
        return None
    root = next((a.split("=", 1)[1] for a in argv if a.startswith("--dataset.root=")), None)
    if root is None or not Path(root).is_dir():
        return None
    import pyarrow.parquet as pq

    for file in sorted(Path(root).rglob("*.parquet")):
        try:
            pq.read_metadata(file)
        except Exception as cause:  # what pyarrow says of it
            prog = _LEROBOT_COMMAND or "lerobot"
            reason = " ".join(str(cause).split())
            return (f"{prog}: error: cannot read the dataset file {file} ({reason}): it is damaged or incomplete; "
                    "export or download the dataset again")  # fmt: skip
    return None


def arm() -> None:
    """Called when one of the plugin's configs is built: under a LeRobot command (``lerobot-*`` in
    ``sys.argv[0]``), install ``excepthook`` once; elsewhere (library use, the plugin's own commands, tests)
    nothing."""
    if _LEROBOT_COMMAND is None and sys.argv and Path(sys.argv[0]).name.startswith("lerobot-"):
        install_excepthook()


def install_excepthook() -> None:
    """For LeRobot's commands: the project's input errors end the process with one line and exit code 2."""
    global _LEROBOT_COMMAND
    previous = sys.excepthook
    prog = Path(sys.argv[0]).name if sys.argv and sys.argv[0] else "lerobot"
    if prog.startswith("lerobot-"):
        _LEROBOT_COMMAND = prog

    def hook(kind, error, tb):
        ours = project_error(error)
        message = one_line(prog, ours) if ours is not None else damaged_dataset_file(error, sys.argv)
        if message is None:
            return previous(kind, error, tb)
        print(message, file=sys.stderr)
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(2)  # an excepthook cannot set the exit code otherwise

    sys.excepthook = hook
