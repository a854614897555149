import numpy as np
import pytest

from lerobot_dcrl.envs import metaworld_tasks as mt


def test_fifty_tasks_with_distinct_descriptions():
    names = mt.task_names()
    assert len(names) == 50
    descriptions = [mt.task_description(n) for n in names]
    assert len(set(descriptions)) == 50  # one dataset indexes tasks by description


def test_folds_partition_the_fifty_tasks_into_ten_folds_of_five():
    folds = [mt.fold_test_tasks(k) for k in range(1, 11)]
    assert all(len(f) == 5 for f in folds)
    flat = [t for f in folds for t in f]
    assert sorted(flat) == mt.task_names()
    for k in range(1, 11):
        train = mt.fold_train_tasks(k)
        assert len(train) == 45 and not set(train) & set(mt.fold_test_tasks(k))


def test_paper_completion_of_the_folds():
    assert "bin-picking-v3" in mt.fold_test_tasks(2)
    assert {"door-unlock-v3", "stick-pull-v3"} <= set(mt.fold_test_tasks(9))
    assert "stick-push-v3" in mt.fold_test_tasks(10)


def test_ml45_is_metaworlds_own_split():
    from metaworld.env_dict import ML45_V3

    assert set(mt.resolve_tasks("ml45")) == set(ML45_V3["test"]) and len(mt.resolve_tasks("ml45")) == 5
    assert set(mt.resolve_tasks("ml45-train")) == set(ML45_V3["train"]) and len(ML45_V3["train"]) == 45


def test_task_spec_groups():
    groups = mt.resolve_task_groups("fold3, reach, easy,fold3-train")
    assert list(groups) == ["fold3", "reach", "easy", "fold3-train"]
    assert groups["reach"] == ["reach-v3"]
    assert groups["fold3"] == mt.fold_test_tasks(3)
    assert len(groups["easy"]) == 28 and len(groups["fold3-train"]) == 45
    assert mt.resolve_tasks("reach-v3,reach,push-v3") == ["reach-v3", "push-v3"]
    assert len(mt.resolve_tasks("all")) == 50


def test_paper_state_selects_hand_objects_goal_gripper():
    obs = np.arange(39, dtype=np.float32)
    state = mt.paper_state(obs)
    assert state.tolist() == [0, 1, 2, 4, 5, 6, 11, 12, 13, 36, 37, 38, 3]
    assert mt.paper_state(np.zeros((7, 3, 39))).shape == (7, 3, 13)
    with pytest.raises(ValueError, match="39-dim"):
        mt.paper_state(np.zeros(13))


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("reach-v9", "unknown Meta-World task 'reach-v9'"),
        ("pick-the-moon", "unknown Meta-World task 'pick-the-moon-v3'"),
        ("fold11", "fold 11 is out of range"),
        ("fold0-train", "fold 0 is out of range"),
        ("foldx", "cannot parse fold spec 'foldx'"),
        (" , ", "empty Meta-World task spec"),
    ],
)
def test_bad_task_specs_name_the_problem(spec, message):
    with pytest.raises(ValueError, match=message):
        mt.resolve_task_groups(spec)
