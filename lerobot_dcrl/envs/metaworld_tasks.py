"""Meta-World v3 task names, natural-language descriptions, the paper's folds and task-spec parsing.

Nothing here imports ``metaworld`` (it is slow and grabs a GL context): the task table is LeRobot's own
``metaworld_config.json`` (``lerobot_compat.metaworld_task_table_path``), read as JSON, so the descriptions we write into datasets are exactly the ``task``
strings LeRobot's Meta-World integration uses, and the ones ``lerobot-eval`` hands to the policy.
"""

import json
import re
from functools import cache

import numpy as np

from lerobot_dcrl.lerobot_compat import metaworld_task_table_path
from lerobot_dcrl.paths import CONFIGS_DIR

FOLDS_FILE = CONFIGS_DIR / "metaworld_folds.json"
N_FOLDS = 10

# LeRobot gives push-v3 and push-back-v3 the same description ("Push the puck to a goal"). One dataset
# indexes tasks by their description, so two tasks sharing one would merge. Meta-World's own paper calls
# push-back "pull a puck to a goal"; we disambiguate push-back-v3 and keep every other description as is.
DESCRIPTION_OVERRIDES = {"push-back-v3": "Push the puck back to a goal"}

# The paper's 13-dim Meta-World state (supplementary 4.1.2): s = (hand xyz, object-1 xyz, object-2 xyz,
# goal xyz, gripper opening), selected from Meta-World v3's 39-dim observation, whose layout is
# hand xyz (0:3), gripper (3), object-1 xyz (4:7) + quat (7:11), object-2 xyz (11:14) + quat (14:18),
# the previous frame's 18 values (18:36), goal xyz (36:39).
PAPER_STATE_INDICES: tuple[int, ...] = (0, 1, 2, 4, 5, 6, 11, 12, 13, 36, 37, 38, 3)
FULL_STATE_DIM = 39
ACTION_DIM = 4


def paper_state(observation: np.ndarray) -> np.ndarray:
    """Select the paper's 13-dim state from (a batch of) 39-dim Meta-World observations (last axis)."""
    if observation.shape[-1] != FULL_STATE_DIM:
        raise ValueError(
            f"expected a {FULL_STATE_DIM}-dim Meta-World observation, got shape {observation.shape}"
        )
    return observation[..., list(PAPER_STATE_INDICES)]


@cache
def _lerobot_task_table() -> dict:
    with open(metaworld_task_table_path()) as f:
        return json.load(f)


def task_names() -> list[str]:
    """The 50 Meta-World v3 task names, sorted."""
    return sorted(_lerobot_task_table()["TASK_DESCRIPTIONS"])


def task_description(task: str) -> str:
    """The natural-language description of a task: the ``task`` string of its dataset frames and eval env."""
    check_task(task)
    return DESCRIPTION_OVERRIDES.get(task, _lerobot_task_table()["TASK_DESCRIPTIONS"][task])


def expert_policy_class_name(task: str) -> str:
    """Name of Meta-World's scripted ``Sawyer...V3Policy`` for a task."""
    check_task(task)
    return _lerobot_task_table()["TASK_POLICY_MAPPING"][task]


def check_task(task: str) -> None:
    if task not in _lerobot_task_table()["TASK_DESCRIPTIONS"]:
        raise ValueError(
            f"unknown Meta-World task {task!r}; expected a v3 name such as 'reach-v3' "
            f"(the 50 names: {', '.join(task_names())})"
        )


@cache
def folds() -> dict[int, list[str]]:
    """The paper's 10 folds: fold number (1-10) -> its five test tasks."""
    with open(FOLDS_FILE) as f:
        raw = json.load(f)["folds"]
    return {int(k): list(v) for k, v in raw.items()}


def fold_test_tasks(k: int) -> list[str]:
    if k not in folds():
        raise ValueError(f"fold {k} is out of range: the paper's folds are numbered 1 to {N_FOLDS}")
    return folds()[k]


def fold_train_tasks(k: int) -> list[str]:
    """The 45 tasks outside fold k (the tasks a model tested on fold k is trained on)."""
    test = set(fold_test_tasks(k))
    return [t for t in task_names() if t not in test]


# Task families (the unrelated-task control draws demonstrations from another family): tasks that share a prefix
# share objects and motions (button-press-topdown and button-press-wall, pick-place and pick-place-wall, ...).
FAMILY_PREFIXES = (
    "button-press", "coffee", "dial", "door", "drawer", "faucet", "handle", "peg", "pick", "plate-slide", "push",
    "reach", "stick", "sweep", "window",
)  # fmt: skip


# Meta-World's own meta-learning split ML45 (metaworld.env_dict.ML45_V3, a test checks it): trained on the other
# 45 tasks, tested on these 5 (the split of the published meta-RL figures)
ML45_TEST_TASKS = ("bin-picking-v3", "box-close-v3", "hand-insert-v3", "door-lock-v3", "door-unlock-v3")


def ml45_tasks(train: bool) -> list[str]:
    """ML45's 5 test tasks, or (``train``) its 45 training tasks, in the registry's order."""
    return [t for t in task_names() if (t in ML45_TEST_TASKS) != train]


def task_family(task: str) -> str:
    """The family of a task: the prefix of ``FAMILY_PREFIXES`` its name starts with, else the task alone
    (``assembly``, ``hammer``, ``bin-picking``, ...)."""
    check_task(task)
    name = task.removesuffix("-v3")
    return next((p for p in FAMILY_PREFIXES if name == p or name.startswith(p + "-")), name)


def difficulty_groups() -> dict[str, list[str]]:
    """LeRobot's Meta-World difficulty groups: easy, medium, hard, very_hard."""
    return dict(_lerobot_task_table()["DIFFICULTY_TO_TASKS"])


def _expand_item(item: str) -> list[str]:
    groups = difficulty_groups()
    if item in groups:
        return list(groups[item])
    if item in ("all", "mt50"):
        return task_names()
    if item in ("ml45", "ml45-train"):
        return ml45_tasks(train=item == "ml45-train")
    if item.startswith("fold"):
        body = item.removeprefix("fold")
        train = body.endswith("-train")
        number = body.removesuffix("-train")
        if not number.isdigit():
            raise ValueError(
                f"cannot parse fold spec {item!r}: expected 'fold<k>' or 'fold<k>-train', k in 1..10"
            )
        k = int(number)
        return fold_train_tasks(k) if train else fold_test_tasks(k)
    name = item if re.search(r"-v\d+$", item) else f"{item}-v3"
    check_task(name)
    return [name]


def resolve_task_groups(spec: str) -> dict[str, list[str]]:
    """Parse a task spec into ordered groups of task names.

    A spec is a comma-separated list of items; each item is a task name ('reach-v3' or 'reach'), a LeRobot
    difficulty group ('easy', 'medium', 'hard', 'very_hard'), 'all', one of the paper's folds: 'fold<k>'
    (its five test tasks) or 'fold<k>-train' (the other 45), or Meta-World's ML45 split: 'ml45' (its five test
    tasks) or 'ml45-train' (its 45 training tasks). Each item becomes one group (``lerobot-eval`` reports per
    group).
    """
    items = [item.strip() for item in spec.split(",") if item.strip()]
    if not items:
        raise ValueError(f"empty Meta-World task spec {spec!r}")
    return {item: _expand_item(item) for item in items}


def resolve_tasks(spec: str) -> list[str]:
    """All task names of a spec, in order, without duplicates."""
    seen: dict[str, None] = {}
    for tasks in resolve_task_groups(spec).values():
        seen.update(dict.fromkeys(tasks))
    return list(seen)
