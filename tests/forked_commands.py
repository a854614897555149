"""Run many short command lines, each in its own process, for the price of one start-up.

``python -m tests.forked_commands commands.json results.json``: the parent imports what the project's and
LeRobot's console scripts import (torch, LeRobot's train and eval scripts, the simulators, the project), then for
each command forks a child that runs the console script's entry point as the installed script would (its name in
``sys.argv[0]``, its arguments after it, its own stdout and stderr, its exit code: ``SystemExit``'s, 1 and the
excepthook for an uncaught exception, whatever ``os._exit`` gives). Each command is therefore a separate process
that exits as the real one does; only the ~6 s of imports are shared. The plugin's entry module
(``lerobot_policy_dcrl``) is NOT imported before the fork: LeRobot's commands import it themselves and it reads
the command's name from ``sys.argv`` (``cli_errors.install_excepthook``).

Input: a JSON list of ``{"argv": [program, *args], "cwd": dir}``; output: a JSON list of
``{"returncode", "stdout", "stderr"}`` in the same order. ``tests/cli.py``'s ``run_forked`` is the caller.
"""

import json
import os
import signal
import sys
import tempfile
import traceback
from importlib.metadata import entry_points
from pathlib import Path

TIMEOUT_S = 300  # a child still running then is killed (SIGALRM) and reported with its signal


def _preimport() -> None:
    import lerobot.scripts.lerobot_eval
    import lerobot.scripts.lerobot_train  # noqa: F401
    import metaworld  # noqa: F401
    import torch  # noqa: F401
    import vizdoom  # noqa: F401

    import datasets_build.export  # noqa: F401
    import lerobot_dcrl.evaluation.protocol
    import lerobot_dcrl.experiments.cli
    import lerobot_dcrl.rl.trainer  # noqa: F401

    assert "lerobot_policy_dcrl" not in sys.modules, (
        "the plugin's entry module must be imported by each command"
    )


def _child(argv: list[str], cwd: str, out: int, err: int) -> None:
    """Never returns: runs ``argv``'s console script and exits with its code."""
    code = 1
    try:
        os.chdir(cwd)
        os.dup2(out, 1)
        os.dup2(err, 2)
        signal.alarm(TIMEOUT_S)
        (script,) = entry_points(group="console_scripts", name=Path(argv[0]).name)
        sys.argv = [Path(argv[0]).name, *argv[1:]]
        try:
            script.load()()
            code = 0
        except SystemExit as stop:
            if stop.code is None or isinstance(stop.code, int):
                code = stop.code or 0
            else:
                print(stop.code, file=sys.stderr)
        except BaseException:  # as the interpreter: the excepthook (the plugin's may end the process), then 1
            sys.excepthook(*sys.exc_info())
    except BaseException:
        traceback.print_exc()
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)


def main() -> None:
    commands_file, results_file = sys.argv[1:]
    commands = json.loads(Path(commands_file).read_text())
    _preimport()
    results = []
    for command in commands:
        with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
            sys.stdout.flush()
            sys.stderr.flush()
            pid = os.fork()
            if pid == 0:
                _child(command["argv"], command["cwd"], out.fileno(), err.fileno())
            _, status = os.waitpid(pid, 0)
            out.seek(0)
            err.seek(0)
            results.append({"returncode": os.waitstatus_to_exitcode(status),
                            "stdout": out.read().decode(errors="replace"),
                            "stderr": err.read().decode(errors="replace")})  # fmt: skip
    Path(results_file).write_text(json.dumps(results))


if __name__ == "__main__":
    main()
