"""Carry an experiment's finished work to another machine, without its datasets.

An experiment at the ``cpu`` scale takes more hours than one sitting, and a sitting may start on a machine
that does not have the previous one's ``outputs/``. Every stage caches in its work directory, and what the
later stages need from an earlier one is small: its checkpoint, not its datasets (the export is
deterministic, so a rerun exports the same episodes again). ``pack`` copies, from each setting's work
directory,

    train/<stage>/done, metrics.jsonl          a finished stage, the RL stage's per-update rows
    train/<stage>/checkpoints/last  (+ target)   the newest checkpoint, with its training state: a stage
                                                 stopped mid-way resumes from it
    train/<stage>/checkpoints/<k>/pretrained_model   the budget curve's steps (``few_shot_heldout.curve_steps``)
                                                 and every kept checkpoint a cached evaluation measured (its
                                                 ``protocol.json``'s policy: e.g. an RL arm at another arm's CPU)
    eval/**                                      every cached evaluation (the protocol's per-task results)

into ``--into`` (a folder to commit, e.g. ``runs/``; a file the stage changed since, such as its ``last``
link or metrics, is updated there, and a pack ahead of the work directory is refused), and ``restore`` copies
them back into the work root, never over a file that is there. Datasets (``data/``), logs and other checkpoints
stay behind; a checkpoint the pack carried as an earlier ``last`` is removed from it once superseded.

    python tools/carry.py --action=pack --settings='[metaworld_fold1_cpu]' --into=runs
    python tools/carry.py --action=restore --into=runs
"""

import json
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path

from lerobot_dcrl.cli_errors import one_line_errors
from lerobot_dcrl.cli_flags import parse_config
from lerobot_dcrl.experiments import stages
from lerobot_dcrl.experiments.scales import get_scale
from lerobot_dcrl.experiments.studies.few_shot_heldout import curve_steps
from lerobot_dcrl.rl.checkpoint import METRICS_FILE

STAGE_FILES = ("done", METRICS_FILE)  # copied as they are, never parsed
SKIPPED_SUFFIXES = (".log", ".lock", ".tmp")


def _copy_new(source: Path, target: Path) -> int:
    """Copy the file or symlink ``source`` to ``target`` unless ``target`` exists; 1 if copied."""
    if target.exists() or target.is_symlink():
        return 0
    target.parent.mkdir(parents=True, exist_ok=True)
    if source.is_symlink():
        target.symlink_to(source.readlink())
    else:
        shutil.copy2(source, target)
    return 1


def _copy_tree(source: Path, target: Path) -> int:
    return sum(
        _copy_new(path, target / path.relative_to(source))
        for path in sorted(source.rglob("*"))
        if (path.is_file() or path.is_symlink()) and not path.name.endswith(SKIPPED_SUFFIXES)
    )


def evaluated_checkpoints(work: Path) -> list[Path]:
    """The kept checkpoints of ``work`` (``train/<stage>/checkpoints/<k>/pretrained_model``) that a cached
    evaluation measured: the policy its ``protocol.json`` names, found by its path from ``train/`` (the work root
    may have been elsewhere); the checkpoints a new machine needs to check those cells against (their weights'
    fingerprint) and to re-derive which checkpoint a study evaluated."""
    found = set()
    for result in (work / "eval").rglob("protocol.json") if (work / "eval").is_dir() else ():
        policy = json.loads(result.read_text()).get("settings", {}).get("policy")
        parts = Path(policy).parts if policy else ()
        if "train" not in parts:
            continue
        candidate = work.joinpath(*parts[len(parts) - 1 - parts[::-1].index("train") :])
        if candidate.parent.name.isdigit() and candidate.is_dir():
            found.add(candidate)
    return sorted(found)


def carried_files(work: Path, keep_steps: list[int]) -> list[Path]:
    """The files of ``work`` (one setting's directory) that ``pack`` carries, relative to it."""
    files = [p for kept in evaluated_checkpoints(work) for p in kept.rglob("*") if p.is_file()]
    for stage in sorted(p for p in (work / "train").glob("*") if p.is_dir()):
        files += [stage / name for name in STAGE_FILES if (stage / name).is_file()]
        checkpoints = stage / "checkpoints"
        last = checkpoints / "last"
        if last.is_symlink() and last.resolve().is_dir():
            files.append(last)
            files += [p for p in last.resolve().rglob("*") if p.is_file()]
        for step in keep_steps:
            kept = checkpoints / f"{step:06d}" / stages.PRETRAINED
            files += [p for p in kept.rglob("*") if p.is_file()] if kept.is_dir() else []
    if (work / "eval").is_dir():
        files += [
            p for p in (work / "eval").rglob("*") if p.is_file() and not p.name.endswith(SKIPPED_SUFFIXES)
        ]
    return sorted({f.relative_to(work) for f in files})


def _pack_file(source: Path, target: Path) -> int:
    """Carry one file into the pack: new, or newer than the pack's copy (a stage went on); 1 if copied. A
    ``checkpoints/last`` link is moved forward only: a pack ahead of the work directory (a new machine that was
    not restored first) is refused, so that a restarted run never hides the carried one."""
    if source.is_symlink() and (target.is_symlink() or target.exists()):
        new, old = source.readlink().name, target.readlink().name
        if new < old:  # the checkpoints are named by their zero-padded step
            raise ValueError(f"{target} links to {old}, ahead of the work directory's {new}: restore first "
                             "(python tools/carry.py --action=restore)")  # fmt: skip
        if new == old:
            return 0
        target.unlink()
    elif target.is_file() and target.read_bytes() == source.read_bytes():
        return 0
    elif target.is_file():
        target.unlink()
    return _copy_new(source, target)


def _prune_superseded(pack_dir: Path, carried: set[Path]) -> None:
    """Remove the pack's checkpoint files that the work directory no longer carries: an earlier ``last``
    (its training state, or all of it where its step is not on the budget curve), superseded once the pack's
    ``last`` has moved forward (never backwards: ``_pack_file``)."""
    for checkpoints in pack_dir.glob("train/*/checkpoints"):
        # walked without following links: `last` is a link to a carried step, never a way into one
        for root, dirs, files in os.walk(checkpoints, topdown=False):
            for name in files:
                path = Path(root) / name
                if not path.is_symlink() and path.relative_to(pack_dir) not in carried:
                    path.unlink()
            for name in dirs:
                directory = Path(root) / name
                if not directory.is_symlink() and not any(directory.iterdir()):
                    directory.rmdir()


def pack(work_root: Path, names: list[str], into: Path, keep_steps: list[int]) -> int:
    copied = 0
    for name in names:
        work = (work_root / name).resolve()
        if not work.is_dir():
            raise FileNotFoundError(f"no work directory {work} to pack")
        carried = carried_files(work, keep_steps)
        # `last` is copied as the link it is (to its step's directory, which is carried under its own name)
        copied += sum(_pack_file(work / f, into / name / f) for f in carried)
        _prune_superseded(into / name, set(carried))
    return copied


def restore(into: Path, work_root: Path) -> int:
    if not into.is_dir():
        raise FileNotFoundError(f"no carried work in {into}")
    # one folder per setting (the folder's own files, such as its README, are not work)
    return sum(
        _copy_tree(setting, work_root / setting.name)
        for setting in sorted(into.iterdir())
        if setting.is_dir()
    )


@dataclass
class CarryConfig:
    """``python tools/carry.py``: pack a work root's stages for a commit, or restore them."""

    # pack (work root -> --into) or restore (--into -> work root).
    action: str = "pack"
    # The experiments' work root (lerobot-dcrl-experiment run --work_root).
    work_root: Path = Path("outputs/experiments")
    # The settings' directories to pack, e.g. --settings='[metaworld_fold1_cpu]' (restore takes all in --into).
    settings: list[str] = field(default_factory=list)
    # The folder the carried files go to (pack) or come from (restore).
    into: Path = Path("runs")
    # The scale whose budget curve's checkpoints (few_shot_heldout.curve_steps) are kept besides the newest.
    scale: str = "cpu"

    def __post_init__(self):
        if self.action not in ("pack", "restore"):
            raise ValueError(f"--action must be pack or restore, got {self.action!r}")
        get_scale(self.scale)  # an unknown scale fails here, in one line
        if self.action == "pack" and not self.settings:
            raise ValueError(
                "--settings is empty: name the work directories to pack, e.g. '[metaworld_fold1_cpu]'"
            )


@one_line_errors("carry")
def main(argv: list[str] | None = None) -> None:
    config = parse_config(CarryConfig, argv, "tools/carry.py")
    if config.action == "pack":
        bc = get_scale(config.scale).bc
        copied = pack(config.work_root, config.settings, config.into, curve_steps(bc.steps, bc.save_freq))
    else:
        copied = restore(config.into, config.work_root)
    print(
        f"{config.action}: {copied} files copied ({config.into} <-> {config.work_root}); files already there kept"
    )


if __name__ == "__main__":
    main()
