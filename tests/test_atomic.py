"""The crash-safe deletion the long jobs share (``lerobot_dcrl.atomic``): a kill part-way through deleting a
directory never leaves a half-deleted directory under its name, and the next run removes what is left."""

import shutil

import pytest

from lerobot_dcrl import atomic


def _tree(root):
    (root / "pretrained_model").mkdir(parents=True)
    (root / "pretrained_model" / "config.json").write_text("{}")
    (root / "training_state").mkdir()
    (root / "training_state" / "rl_state.json").write_text("{}")


def test_a_deletion_killed_part_way_leaves_nothing_under_the_name_and_the_next_run_clears_it(
    tmp_path, monkeypatch
):
    target = tmp_path / "checkpoints" / "000019"
    _tree(target)
    kept = tmp_path / "checkpoints" / "000020"
    _tree(kept)
    real_rmtree = shutil.rmtree

    def killed_rmtree(path, *args, **kwargs):  # deletes one file, then the process "dies"
        next(p for p in sorted(path.rglob("*")) if p.is_file() and p.name != atomic.STAGING_MARKER).unlink()
        raise KeyboardInterrupt

    monkeypatch.setattr(atomic.shutil, "rmtree", killed_rmtree)
    with pytest.raises(KeyboardInterrupt):
        atomic.remove_directory(target)
    monkeypatch.setattr(atomic.shutil, "rmtree", real_rmtree)

    assert not target.exists()  # gone from its name at once: never seen half-deleted
    leftovers = [p for p in target.parent.iterdir() if p.name.startswith(".")]
    assert len(leftovers) == 1 and (leftovers[0] / atomic.STAGING_MARKER).is_file()  # only the marked trash
    assert atomic.remove_stale_in(target.parent) == leftovers
    assert sorted(p.name for p in target.parent.iterdir()) == ["000020"]  # nothing else touched
    assert (kept / "pretrained_model" / "config.json").is_file()


def test_stale_removal_spares_unmarked_hidden_directories(tmp_path):
    mine = tmp_path / ".000019.old-abc"  # the trash's name, but not made by a job (no marker)
    mine.mkdir()
    (mine / "notes.txt").write_text("the user's")
    assert atomic.remove_stale_in(tmp_path) == []
    assert atomic.remove_stale(tmp_path / "000019") == []
    assert (mine / "notes.txt").read_text() == "the user's"
