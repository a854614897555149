"""Crash-safe file operations shared by the long jobs (export, expert training, RL, REPTILE, fine-tuning).

- A reader of a target never sees a half-written directory: its new content is built in a staging directory
  beside it and renamed into place (``building``, ``replace_directory``).
- Nothing the user made is deleted: a job deletes only directories it created itself, which are unique
  (``tempfile.mkdtemp``) and hold a marker file (``STAGING_MARKER``). A killed job leaves its marked staging
  directory behind; the next run of the job removes it (``remove_stale``, ``remove_stale_in``), and nothing
  else. A directory a job deletes is first renamed into such a marked trash directory (``remove_directory``), so
  a kill during the deletion never leaves a half-deleted directory under its name; a marked directory is deleted
  with its marker last (``_delete_marked``), so a kill part-way leaves it marked (or empty) for the next run.
- Two runs of a job on the same output do not interleave: ``exclusive`` takes an advisory lock
  (``filelock``, an ``fcntl`` lock on Linux) that the OS releases when the process dies, so a crashed run
  never leaves it stuck; the second run refuses at once.
"""

import glob
import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from filelock import FileLock, Timeout

STAGING_MARKER = ".dcrl-staging"  # in every directory a job creates and may delete
_KINDS = ("incomplete", "old")  # staging of a new content / trash of the replaced one


def write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (a reader sees the old file or the new one, whole)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.NamedTemporaryFile(
        "w", dir=path.parent, prefix=f".{path.name}.", suffix=".tmp", delete=False
    ) as f:
        f.write(text)
    os.replace(f.name, path)


def write_json(path: Path, content) -> None:
    """Write ``content`` as JSON to ``path`` atomically (``write_text``)."""
    write_text(path, json.dumps(content, indent=2))


def _marked_directory(target: Path, kind: str) -> Path:
    target.parent.mkdir(parents=True, exist_ok=True)
    directory = Path(tempfile.mkdtemp(prefix=f".{target.name}.{kind}-", dir=target.parent))
    (directory / STAGING_MARKER).touch()
    return directory


def _delete_marked(directory: Path) -> None:
    """Delete the marked ``directory``, its marker last (``shutil.rmtree`` alone may delete the marker first, and a
    kill after that would leave an unmarked directory that no later run may remove)."""
    for child in directory.iterdir():
        if child.name == STAGING_MARKER:
            continue
        if child.is_dir() and not child.is_symlink():
            shutil.rmtree(child)
        else:
            child.unlink()
    shutil.rmtree(directory)


def _remove_marked(pattern: str, parent: Path) -> list[Path]:
    removed = []
    for kind in _KINDS:
        for path in Path(parent).glob(f"{pattern}.{kind}-*"):
            if (path / STAGING_MARKER).is_file():
                _delete_marked(path)
                removed.append(path)
            elif path.is_dir() and not path.is_symlink() and not any(path.iterdir()):
                path.rmdir()  # emptied by a kill between its marker's deletion and its own: holds nothing
                removed.append(path)
    return removed


def remove_stale(target: Path) -> list[Path]:
    """Delete the staging and trash directories that killed jobs left beside ``target`` (marked ones only)."""
    return _remove_marked(f".{glob.escape(Path(target).name)}", Path(target).parent)


def remove_stale_in(parent: Path) -> list[Path]:
    """Delete the staging and trash directories that killed jobs left in ``parent``, whatever their target
    (marked ones only): for a job that holds ``parent``'s lock, any there are leftovers."""
    return _remove_marked(".*", parent)


def remove_directory(target: Path) -> None:
    """Delete ``target``, a directory the job made: renamed at once into a fresh marked trash directory (one
    atomic step), then deleted there; a kill leaves only the trash, which ``remove_stale`` (or ``remove_stale_in``)
    removes."""
    trash = _marked_directory(Path(target), "old")
    Path(target).rename(trash / Path(target).name)
    _delete_marked(trash)


def replace_directory(new: Path, target: Path) -> None:
    """Move ``new`` to ``target``, replacing any previous ``target`` (each step is an atomic rename; the
    previous content goes to a fresh trash directory, the only thing deleted)."""
    trash = _marked_directory(target, "old")
    if target.exists():
        target.rename(trash / target.name)
    new.rename(target)
    _delete_marked(trash)


@contextmanager
def building(target: Path) -> Iterator[Path]:
    """Yield a path (not existing yet) to build ``target``'s new content at; it replaces ``target`` when the
    block ends without an exception. The staging directory around it is ours and removed in every case."""
    target = Path(target)
    staging = _marked_directory(target, "incomplete")
    try:
        yield staging / target.name
        replace_directory(staging / target.name, target)
    finally:
        if staging.is_dir():
            _delete_marked(staging)


@contextmanager
def exclusive(lock_file: Path, what: str) -> Iterator[None]:
    """Hold the advisory lock ``lock_file`` for the block; if another live process holds it, refuse at once
    with an error naming ``what`` is busy."""
    lock_file = Path(lock_file)
    lock_file.parent.mkdir(parents=True, exist_ok=True)
    lock = FileLock(lock_file)
    try:
        lock.acquire(timeout=0)
    except Timeout:
        raise RuntimeError(
            f"{what} is in use by another running process (it holds {lock_file}); wait for it to end"
        ) from None
    try:
        yield
    finally:
        lock.release()
