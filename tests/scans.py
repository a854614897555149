"""The sources the scan tests read (a lookup that must stay in one home: protocol keys, claims, suite results, RL
metrics, tables and figures): every Python file of the project's code folders, minus the homes a scan allows."""

from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
SCANNED_FOLDERS = ("lerobot_dcrl", "datasets_build", "benchmarks", "tools", "scripts")


def code_files(*homes: str) -> list[Path]:
    """The scanned folders' Python files, except ``homes`` (paths relative to the repository)."""
    return [p for folder in SCANNED_FOLDERS for p in sorted((REPO / folder).rglob("*.py"))
            if str(p.relative_to(REPO)) not in homes]  # fmt: skip
