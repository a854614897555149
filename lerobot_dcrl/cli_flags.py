"""Flags of the project's commands in LeRobot's (draccus's) vocabulary.

LeRobot's commands take ``--output_dir``, ``--policy.path``, ``--dataset.root``, ``--eval.n_episodes``, and
booleans as ``--flag=true``, parsed by draccus from a config dataclass whose field comments are the ``--help``.
The project's commands, the experiments' ``python -m`` scripts, and the standalone scripts of ``benchmarks/``
and ``tools/`` do the same through ``parse_config`` (``tools/gpu_train_dcbc.py``, for a GPU machine without
LeRobot, loads this module without running the package's ``__init__``).
"""

import dataclasses
from collections.abc import Sequence
from pathlib import Path


@dataclasses.dataclass
class DatasetFlags:
    # The dataset's directory (a dataset of lerobot-dcrl-export; required).
    root: Path | None = None
    # Its id (default: the benchmark's, local/dcrl_metaworld or local/dcrl_maze).
    repo_id: str | None = None


@dataclasses.dataclass
class DatasetRootFlags:
    # The dataset's directory (a dataset of lerobot-dcrl-export; what each command needs of it: its --help).
    root: Path | None = None


@dataclasses.dataclass
class HubPushFlags:
    # Upload the result, with its model card, to --policy.repo_id (the token of huggingface-cli login).
    push_to_hub: bool = False
    # The Hub model repository <user>/<name> of --policy.push_to_hub.
    repo_id: str | None = None
    # Make a new Hub repository private (default: the Hub's default).
    private: bool | None = None


def settings_of(config, settings_class: type):
    """The ``settings_class`` part of a command's ``config`` (a config that extends the settings with the
    command's own flags): what the run stores and compares on resume."""
    return settings_class(**{f.name: getattr(config, f.name) for f in dataclasses.fields(settings_class)})


def required(value, flag: str, what: str):
    """``value`` of a required flag, or a one-line error naming it."""
    if value is None:
        raise ValueError(f"--{flag} is required: {what}")
    return value


def split_command(
    commands: Sequence[str], usage: str, doc: str, argv: Sequence[str] | None
) -> tuple[str | None, list[str]]:
    """A command with sub-commands (``prog run ...``, ``prog report ...``): the sub-command and the rest of the
    command line (``--help`` alone prints ``usage`` and ``doc`` and gives ``(None, [])``); no or an unknown
    sub-command is a ``ValueError`` naming them."""
    import sys

    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] in (["-h"], ["--help"]):
        print(f"usage: {usage}\n\n{doc}")
        return None, []
    if not argv or argv[0] not in commands:
        raise ValueError(
            f"name a command ({' or '.join(commands)}), got {' '.join(argv[:1]) or 'none'}: {usage}"
        )
    return argv[0], argv[1:]


def parse_config(config_class: type, argv: Sequence[str] | None, prog: str):
    """``config_class`` from the command line (``argv``; None: ``sys.argv[1:]``), as draccus parses LeRobot's
    commands; a value draccus cannot decode (``--episodes=x``) is a ``ValueError`` naming the flag, so that the
    command's ``one_line_errors`` prints it in one line (a config's own checks keep their messages)."""
    import draccus
    from draccus.utils import DecodingError

    try:
        return draccus.parse(config_class, args=argv, prog=prog)
    except DecodingError as error:
        raise ValueError(" ".join(str(error).split())) from None
