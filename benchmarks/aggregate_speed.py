"""Aggregating an export's per-task parts: one growing data file (LeRobot's default) against a file per part.

``lerobot-dcrl-export`` writes each task to a part dataset (``<root>.parts/<task>``) and aggregates the parts with
LeRobot's ``aggregate_datasets``. With ``concatenate_data=True`` (LeRobot's default) every part is appended to one
parquet file that is read and rewritten each time, so the cost grows with the square of the parts; with
``concatenate_data=False`` each part's file is copied as a file of its own. In one run, on the first ``--parts``
parts of an export's parts folder, this times both, checks that the two datasets hold the same frames, and prints

    aggregate concatenated/per-part: <ratio> (<parts> parts: <a> s vs <b> s)

    .venv/bin/python benchmarks/aggregate_speed.py --parts_dir=outputs/experiments/maze_hidden_goal_cpu/data/plain.parts --parts=100
"""

import os
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")

from lerobot_dcrl.cli_errors import one_line_errors
from lerobot_dcrl.cli_flags import parse_config, required


@dataclass
class AggregateSpeedConfig:
    """``python benchmarks/aggregate_speed.py``: LeRobot's aggregation of an export's parts, both ways."""

    # An export's parts folder (<dataset root>.parts, kept unless --remove_parts=true; required).
    parts_dir: Path | None = None
    # How many of its parts (in name order) to aggregate.
    parts: int = 100

    def __post_init__(self):
        required(self.parts_dir, "parts_dir", "an export's parts folder (<dataset root>.parts)")
        if self.parts < 1:
            raise ValueError(f"--parts must be >= 1, got {self.parts}")


def aggregate(parts: list[Path], out: Path, concatenate: bool) -> float:
    from lerobot.datasets.aggregate import aggregate_datasets

    start = time.perf_counter()
    aggregate_datasets(repo_ids=[f"parts/{p.name}" for p in parts], aggr_repo_id="local/aggregate_speed",
                       roots=parts, aggr_root=out, concatenate_data=concatenate)  # fmt: skip
    return time.perf_counter() - start


def frames(root: Path) -> list[tuple]:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    data = LeRobotDataset("local/aggregate_speed", root=root).hf_dataset.with_format("numpy")[:]
    return sorted(zip(data["episode_index"].tolist(), data["frame_index"].tolist(), data["task_index"].tolist(),
                      map(tuple, data["observation.state"].tolist()), strict=True))  # fmt: skip


@one_line_errors("benchmarks/aggregate_speed.py")
def main(argv: list[str] | None = None) -> None:
    config = parse_config(AggregateSpeedConfig, argv, "benchmarks/aggregate_speed.py")
    parts = sorted(p for p in config.parts_dir.iterdir() if (p / "meta" / "info.json").is_file())[
        : config.parts
    ]
    if not parts:
        raise ValueError(f"no part datasets in {config.parts_dir}")
    with tempfile.TemporaryDirectory() as scratch:
        times = {c: aggregate(parts, Path(scratch) / str(c), c) for c in (True, False)}
        assert frames(Path(scratch) / "True") == frames(Path(scratch) / "False"), (
            "the two hold different frames"
        )
        shutil.rmtree(scratch, ignore_errors=True)
    print(f"aggregate concatenated/per-part: {times[True] / times[False]:.2f} ({len(parts)} parts: "
          f"{times[True]:.1f} s vs {times[False]:.1f} s)")  # fmt: skip


if __name__ == "__main__":
    main()
