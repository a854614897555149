"""Flags of the project's argparse commands in LeRobot's (draccus's) vocabulary.

LeRobot's commands take ``--output_dir``, ``--policy.path``, ``--dataset.root``, ``--eval.n_episodes``, and
booleans as ``--flag=true``. The project's commands that are plain ``argparse`` (the exporter, the experts'
trainer, fine-tuning, REPTILE) use the same names and the same boolean syntax, through these helpers.
"""

import argparse
import dataclasses
import typing

TRUE, FALSE = ("true", "1", "yes"), ("false", "0", "no")


def parse_bool(text: str) -> bool:
    """``true``/``false`` (also 1/0, yes/no; any case), as draccus reads a boolean flag."""
    lowered = str(text).lower()
    if lowered not in TRUE + FALSE:
        raise argparse.ArgumentTypeError(f"expected true or false, got {text!r}")
    return lowered in TRUE


def add_bool(parser: argparse.ArgumentParser, flag: str, help: str, default: bool = False) -> None:
    """``--flag``, ``--flag=true`` or ``--flag=false`` (read as ``args.<last part of the flag>``)."""
    parser.add_argument(
        flag, dest=flag.lstrip("-").split(".")[-1], type=parse_bool, nargs="?", const=True, default=default, metavar="{true,false}",
        help=f"{help} (default {str(default).lower()})",
    )  # fmt: skip


def add_settings(parser: argparse.ArgumentParser, settings: type, helps: dict[str, str]) -> None:
    """One ``--<field>`` per field of the ``settings`` dataclass, typed and defaulted by it; ``helps``: the
    meaning of every field (a missing one is a bug: every flag is documented in ``--help``)."""
    hints = typing.get_type_hints(settings)
    for field in dataclasses.fields(settings):  # `float | None` parses as a float
        kind = next(
            t for t in typing.get_args(hints[field.name]) or [hints[field.name]] if t is not type(None)
        )
        parser.add_argument(f"--{field.name}", type=kind, default=field.default,
                            help=f"{helps[field.name]} (default {field.default})")  # fmt: skip


def settings_from(args: argparse.Namespace, settings: type):
    """The ``settings`` dataclass of the parsed ``add_settings`` flags."""
    return settings(**{f.name: getattr(args, f.name) for f in dataclasses.fields(settings)})


def add_push_flags(parser: argparse.ArgumentParser) -> None:
    """``--policy.push_to_hub``, ``--policy.repo_id``, ``--policy.private``: as ``lerobot-train``'s (read as
    ``args.push_to_hub``, ``args.hub_repo_id``, ``args.private``)."""
    add_bool(
        parser,
        "--policy.push_to_hub",
        "upload the trained checkpoint, with its model card, to --policy.repo_id",
    )
    parser.add_argument(
        "--policy.repo_id", dest="hub_repo_id", default=None, help="the Hub model repository <user>/<name>"
    )
    parser.add_argument(
        "--policy.private", dest="private", type=parse_bool, default=None, metavar="{true,false}",
        help="make a new Hub repository private (default: the Hub's default)",
    )  # fmt: skip
