"""The crash-safe deletion the long jobs share (``lerobot_dcrl.atomic``): a kill part-way through deleting a
directory never leaves a half-deleted directory under its name, and the next run removes what is left."""

import os

import pytest

from lerobot_dcrl import atomic


def _tree(root):
    (root / "pretrained_model").mkdir(parents=True)
    (root / "pretrained_model" / "config.json").write_text("{}")
    (root / "training_state").mkdir()
    (root / "training_state" / "rl_state.json").write_text("{}")


class _Killed(BaseException):  # the process "dies" (no handler of the job catches it)
    pass


def _kill_after(monkeypatch, deletions: int) -> None:
    """Make the ``deletions + 1``-th file or folder deletion kill the process, with every folder listed with the
    job's marker first (the order in which ``shutil.rmtree`` alone would lose the marker before the rest)."""
    real_scandir, real_unlink, real_rmdir = os.scandir, os.unlink, os.rmdir
    count = [0]

    class MarkerFirst:
        def __init__(self, *args, **kwargs):
            with real_scandir(*args, **kwargs) as entries:
                self.entries = sorted(entries, key=lambda e: e.name != atomic.STAGING_MARKER)

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return False

        def __iter__(self):
            return iter(self.entries)

        def close(self):
            pass

    def deleting(real):
        def delete(*args, **kwargs):
            if count[0] == deletions:
                raise _Killed
            count[0] += 1
            return real(*args, **kwargs)

        return delete

    monkeypatch.setattr(os, "scandir", MarkerFirst)
    monkeypatch.setattr(os, "unlink", deleting(real_unlink))
    monkeypatch.setattr(os, "rmdir", deleting(real_rmdir))


def _finished_before_the_kill(action, path, deletions: int) -> bool:
    """Run ``action(path)`` with a kill at its ``deletions + 1``-th deletion (``_kill_after``); True if it ended
    first."""
    with pytest.MonkeyPatch.context() as monkeypatch:
        _kill_after(monkeypatch, deletions)
        try:
            action(path)
        except _Killed:
            return False
    return True


def _trash_left_as_it_should(path) -> bool:  # marked until it is empty
    return (path / atomic.STAGING_MARKER).is_file() or not any(path.iterdir())


def test_a_deletion_killed_at_any_step_leaves_nothing_under_the_name_and_the_next_run_clears_it(tmp_path):
    for deletions in range(100):  # a kill after 0, 1, 2, ... deletions, until the deletion finishes
        root = tmp_path / f"kill-{deletions}" / "checkpoints"
        target, kept = root / "000019", root / "000020"
        _tree(target), _tree(kept)
        finished = _finished_before_the_kill(atomic.remove_directory, target, deletions)
        assert not target.exists()  # gone from its name at once: never seen half-deleted
        leftovers = sorted(p for p in root.iterdir() if p.name.startswith("."))
        assert all(_trash_left_as_it_should(p) for p in leftovers), deletions
        assert atomic.remove_stale_in(root) == leftovers
        assert sorted(p.name for p in root.iterdir()) == ["000020"]  # nothing else touched
        assert (kept / "pretrained_model" / "config.json").is_file()
        if finished:
            assert deletions > 4  # the kills above landed at every step of a real deletion
            return
    raise AssertionError("the deletion never finished")


def test_a_stale_removal_killed_at_any_step_is_finished_by_the_next(tmp_path):
    for deletions in range(100):
        root = tmp_path / f"kill-{deletions}"
        trash = atomic._marked_directory(root / "000019", "old")
        _tree(trash / "000019")
        finished = _finished_before_the_kill(atomic.remove_stale_in, root, deletions)
        assert not trash.exists() or _trash_left_as_it_should(trash), deletions
        atomic.remove_stale_in(root)
        assert list(root.iterdir()) == []
        if finished:
            return
    raise AssertionError("the stale removal never finished")


def test_stale_removal_spares_unmarked_hidden_directories(tmp_path):
    mine = tmp_path / ".000019.old-abc"  # the trash's name, but not made by a job (no marker)
    mine.mkdir()
    (mine / "notes.txt").write_text("the user's")
    assert atomic.remove_stale_in(tmp_path) == []
    assert atomic.remove_stale(tmp_path / "000019") == []
    assert (mine / "notes.txt").read_text() == "the user's"
