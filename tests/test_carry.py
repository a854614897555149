"""``tools/carry.py`` on a hand-built work directory: what is carried and what stays behind, a
pack that follows a stage going on, one that would go backwards (refused), and a restore that overwrites nothing.
(The experiment resumed from a carried pack, end to end: tests/test_few_shot_heldout.py.)"""

import pytest

from tests.cli import load_tool

carry = load_tool("carry")


def _checkpoint(stage, step: int) -> None:
    for part in ("pretrained_model", "training_state"):
        directory = stage / "checkpoints" / f"{step:06d}" / part
        directory.mkdir(parents=True)
        (directory / "weights.safetensors").write_text(f"{step} {part}")
    last = stage / "checkpoints" / "last"
    if last.is_symlink():
        last.unlink()
    last.symlink_to(f"{step:06d}")


def test_pack_carries_the_newest_checkpoint_and_evaluations_and_follows_the_run(tmp_path):
    work = tmp_path / "outputs" / "setting"
    stage = work / "train" / "dcrl"
    for step in (100, 200, 300):
        _checkpoint(stage, step)
    (stage / "metrics.jsonl").write_text('{"frames": 1}\n')
    (work / "data" / "plain").mkdir(parents=True)
    (work / "data" / "plain" / "episodes.parquet").write_text("a dataset")
    (work / "eval" / "cell").mkdir(parents=True)
    (work / "eval" / "cell" / "protocol.json").write_text("{}")
    # a cell of the kept checkpoint 000200 (measured where the work root was elsewhere): that checkpoint goes too
    (work / "eval" / "at_200").mkdir(parents=True)
    measured = "/elsewhere/outputs/setting/train/dcrl/checkpoints/000200/pretrained_model"
    (work / "eval" / "at_200" / "protocol.json").write_text(f'{{"settings": {{"policy": "{measured}"}}}}')
    (work / "train" / "dcrl.log").write_text("a log")
    runs = tmp_path / "runs"

    assert carry.pack(tmp_path / "outputs", ["setting"], runs, keep_steps=[100]) > 0
    carried = {p.relative_to(runs / "setting").as_posix() for p in runs.rglob("*") if p.is_file()}
    assert carried == {"train/dcrl/metrics.jsonl", "eval/cell/protocol.json", "eval/at_200/protocol.json",
                       "train/dcrl/checkpoints/000200/pretrained_model/weights.safetensors",
                       "train/dcrl/checkpoints/000300/pretrained_model/weights.safetensors",
                       "train/dcrl/checkpoints/000300/training_state/weights.safetensors",
                       "train/dcrl/checkpoints/000100/pretrained_model/weights.safetensors"}  # fmt: skip
    assert (runs / "setting" / "train" / "dcrl" / "checkpoints" / "last").readlink().name == "000300"

    _checkpoint(stage, 400)  # the run went on
    (stage / "metrics.jsonl").write_text('{"frames": 1}\n{"frames": 2}\n')
    assert (
        carry.pack(tmp_path / "outputs", ["setting"], runs, keep_steps=[100]) == 4
    )  # link, metrics, 000400 x 2
    assert (runs / "setting" / "train" / "dcrl" / "checkpoints" / "last").readlink().name == "000400"
    assert (runs / "setting" / "train" / "dcrl" / "metrics.jsonl").read_text().count("\n") == 2
    # the earlier `last` is superseded: its training state leaves the pack (a curve step keeps its policy)
    _checkpoint(stage, 500)
    carry.pack(tmp_path / "outputs", ["setting"], runs, keep_steps=[100, 400])
    checkpoints = runs / "setting" / "train" / "dcrl" / "checkpoints"
    assert sorted(p.relative_to(checkpoints).as_posix() for p in checkpoints.rglob("*") if p.is_file()) == [
        "000100/pretrained_model/weights.safetensors",
        "000200/pretrained_model/weights.safetensors",
        "000400/pretrained_model/weights.safetensors",
        "000500/pretrained_model/weights.safetensors",
        "000500/training_state/weights.safetensors",
    ]
    assert not (checkpoints / "000300").exists() and not (checkpoints / "000400" / "training_state").exists()

    fresh = tmp_path / "new_machine"
    assert carry.restore(runs, fresh) > 0 and carry.restore(runs, fresh) == 0  # nothing overwritten
    restored = fresh / "setting" / "train" / "dcrl" / "checkpoints" / "last" / "training_state"
    assert (restored / "weights.safetensors").read_text() == "500 training_state"
    assert not (fresh / "setting" / "data").exists()

    restarted = tmp_path / "restarted"  # a new machine that trained again without restoring first
    _checkpoint(restarted / "setting" / "train" / "dcrl", 100)
    with pytest.raises(ValueError, match="ahead of the work directory's 000100: restore first"):
        carry.pack(restarted, ["setting"], runs, keep_steps=[])
    with pytest.raises(ValueError, match="--action must be pack or restore"):
        carry.CarryConfig(action="push")
