"""Crash-safe file operations shared by the long jobs (export, expert training): a reader of the target never
sees a half-written directory."""

import shutil
from pathlib import Path


def replace_directory(new: Path, target: Path) -> None:
    """Move ``new`` to ``target``, replacing any previous ``target`` (each step is an atomic rename)."""
    old = target.with_name(target.name + ".old")
    shutil.rmtree(old, ignore_errors=True)
    if target.exists():
        target.rename(old)
    new.rename(target)
    shutil.rmtree(old, ignore_errors=True)
