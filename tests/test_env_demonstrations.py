"""Demonstrations in the dcrl_metaworld observation, the env config, and its errors."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from datasets_build.export import DEFAULT_REPO_ID
from lerobot_dcrl.demos.dataset import DemonstrationBank
from lerobot_dcrl.envs import metaworld_tasks
from lerobot_dcrl.envs.benchmarks import MAZE, METAWORLD
from lerobot_dcrl.envs.configs import DcrlMetaworldEnvConfig
from lerobot_dcrl.envs.demonstrations import make_env_with_demonstrations
from tests.conftest import EXPORT_EPISODES, EXPORT_TASKS, MAZE_REPO_ID
from tests.lerobot_envs import make_envs, raw


def _stored_episodes(root, task):
    frames = LeRobotDataset(DEFAULT_REPO_ID, root=root).hf_dataset.with_format("numpy")[:]
    task_index = LeRobotDataset(DEFAULT_REPO_ID, root=root).meta.tasks.loc[
        metaworld_tasks.task_description(task)
    ]
    vectors = np.concatenate([frames["observation.state"], frames["action"]], axis=1)
    rows = np.asarray(frames["task_index"]) == int(task_index["task_index"])
    episodes = np.asarray(frames["episode_index"])
    return [vectors[rows & (episodes == e)] for e in np.unique(episodes[rows])]


# check_env on the env as it is built: its demonstrations wrapper included
WRAPPED = "ignore:.*is different from the unwrapped version:UserWarning"


@pytest.mark.filterwarnings(WRAPPED)
def test_env_samples_distinct_stored_demonstrations_of_its_task(exported_root):
    env = make_env_with_demonstrations(
        METAWORLD, "push-v3", n_demos=2, demo_root=str(exported_root), render_frames=False
    )
    check_env(env, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    assert obs["demos"].shape == (2, 500, 43) and obs["demo_lengths"].shape == (2,)
    stored = _stored_episodes(exported_root, "push-v3")
    matched = []
    for demo, length in zip(obs["demos"], obs["demo_lengths"], strict=True):
        assert not demo[length:].any()  # zero padding past the length
        matches = [
            i for i, ep in enumerate(stored) if len(ep) == length and np.array_equal(ep, demo[:length])
        ]
        assert len(matches) == 1
        matched.append(matches[0])
    assert len(set(matched)) == 2  # distinct demonstrations
    step_obs, *_ = env.step(np.zeros(4, np.float32))
    np.testing.assert_array_equal(step_obs["demos"], obs["demos"])  # fixed for the episode
    env.close()


@pytest.mark.parametrize("benchmark", [METAWORLD, MAZE], ids=lambda b: b.name)
def test_both_envs_get_their_demonstrations_from_the_wrapper_drawn_after_their_own_reset(benchmark, request):
    """The one demonstrations wrapper (``demos.source.Demonstrations``) puts the collection in both envs: the
    env class's own observations are ``agent_pos`` only, and the env of the gym id carries, at its reset and at
    every step, the same state and the collection the env's seeded RNG draws right after the env's own reset
    (the maze draws its start, goal and orientation from it first; Meta-World its positions from its
    simulator's)."""
    metaworld = benchmark is METAWORLD
    root = str(request.getfixturevalue("exported_root" if metaworld else "maze_root"))
    task, repo_id = ("push-v3", DEFAULT_REPO_ID) if metaworld else ("MAP51", MAZE_REPO_ID)
    options = {"render_frames": False} if metaworld else {}
    action = np.zeros(4, np.float32) if metaworld else 0
    description = benchmark.task_description(task)
    env = gym.make(benchmark.gym_id, task=task, n_demos=2, demo_repo_id=repo_id, demo_root=root, **options)
    bare = benchmark.make_env(task, **options)  # the env class alone
    assert set(bare.observation_space.spaces) == {"agent_pos"}
    assert set(env.observation_space.spaces) == {"agent_pos", "demos", "demo_lengths"}
    bank = DemonstrationBank.from_dataset(repo_id, root, tasks=[description])
    for seed in (0, 1):
        observations = [env.reset(seed=seed)[0]]
        expected = [bare.reset(seed=seed)[0]]
        collection = bank.sample(description, 2, bare.np_random, benchmark.episode_length)
        observations.append(env.step(action)[0])
        expected.append(bare.step(action)[0])
        for observation, state in zip(observations, expected, strict=True):
            assert env.observation_space.contains(observation)
            np.testing.assert_array_equal(observation["agent_pos"], state["agent_pos"])
            np.testing.assert_array_equal(observation["demos"], collection.demos)
            np.testing.assert_array_equal(observation["demo_lengths"], collection.lengths)
    env.close()
    bare.close()


def test_the_wrapper_refuses_an_env_without_a_state_to_match_the_demonstrations_against():
    from lerobot_dcrl.demos.source import Demonstrations

    with pytest.raises(ValueError, match="needs dict observations with 'agent_pos'"):
        Demonstrations(gym.make("CartPole-v1"), "balance", "Balance a pole", 1, None, "data", 500)


def test_demonstrations_are_resampled_per_reset_and_controlled_by_the_seed(exported_root):
    env = make_env_with_demonstrations(
        METAWORLD, "reach-v3", n_demos=1, demo_root=str(exported_root), render_frames=False
    )
    first = [env.reset(seed=s)[0]["demo_lengths"][0] for s in range(8)]
    again = [env.reset(seed=s)[0]["demo_lengths"][0] for s in range(8)]
    assert first == again
    assert len(set(first)) == EXPORT_EPISODES  # both stored demonstrations get drawn
    env.close()


@pytest.mark.filterwarnings(WRAPPED)
def test_n_demos_unset_sends_no_demonstration_key_and_zero_an_explicit_empty_collection():
    unset = make_env_with_demonstrations(METAWORLD, "reach-v3", render_frames=False)
    assert set(unset.reset(seed=0)[0]) == {"agent_pos"}
    zero = make_env_with_demonstrations(METAWORLD, "reach-v3", n_demos=0, render_frames=False)
    check_env(zero, skip_render_check=True)
    obs, _ = zero.reset(seed=0)
    assert set(obs) == {"agent_pos", "demo_lengths"} and obs["demo_lengths"].tolist() == [0]


def test_a_policy_with_demonstrations_refuses_an_observation_without_them(exported_root):
    """The forgotten ``--env.n_demos``: an error naming the flag, not no-demonstration actions; an explicit
    empty collection (``--env.n_demos=0``) is the n = 0 condition and acts."""
    import torch

    from lerobot_dcrl.configuration_dcrl import DcrlConfig
    from lerobot_dcrl.modeling_dcrl import DcrlPolicy

    config = DcrlConfig(device="cpu", use_paper_state=False, max_demos=2)
    config.input_features = {"observation.state": PolicyFeature(type=FeatureType.STATE, shape=(39,))}
    config.output_features = {"action": PolicyFeature(type=FeatureType.ACTION, shape=(4,))}
    policy = DcrlPolicy(config).eval()
    state = torch.zeros(3, 39)
    with pytest.raises(ValueError, match=r"takes demonstrations \(max_demos=2\).*pass --env.n_demos=N"):
        policy.select_action({"observation.state": state})
    policy.reset()
    action = policy.select_action({"observation.state": state, "observation.demo_lengths": torch.zeros(3, 1)})
    assert action.shape == (3, 4) and torch.isfinite(action).all()
    policy.reset()
    two = {"observation.demos": torch.zeros(2, 1, 5, 43), "observation.demo_lengths": torch.full((2, 1), 5)}
    with pytest.raises(ValueError, match="states of 3 episodes, but the demonstrations are of 2"):
        policy.select_action({"observation.state": state, **two})
    policy.reset()
    with pytest.raises(ValueError, match=r"non-zero lengths but the batch has no observation\.demos"):
        policy.select_action({"observation.state": state, "observation.demo_lengths": torch.ones(3, 1)})


def test_config_builds_lerobot_vector_envs_per_group_and_task(exported_root):
    config = DcrlMetaworldEnvConfig(task="reach,push-v3", n_demos=2, demo_root=str(exported_root))
    envs = make_envs(config, n_envs=2)
    assert {g: list(t) for g, t in envs.items()} == {"reach": [0], "push-v3": [0]}
    vec = envs["push-v3"][0]
    obs, _ = vec.reset(seed=[0, 1])
    obs = raw(obs)
    assert obs["demos"].shape == (2, 2, 500, 43) and obs["agent_pos"].shape == (2, 39)
    assert list(vec.call("task_description")) == [metaworld_tasks.task_description("push-v3")] * 2
    assert vec.call("_max_episode_steps") == (500, 500)
    for group in envs.values():
        for env in group.values():
            env.close()


def test_fold_groups():
    groups = make_envs(DcrlMetaworldEnvConfig(task="fold3"), n_envs=1)
    assert list(groups) == ["fold3"] and len(groups["fold3"]) == 5


@pytest.mark.parametrize(
    ("kwargs", "error", "message"),
    [
        ({"task": "reach-v7"}, ValueError, "unknown Meta-World task 'reach-v7'"),
        ({"task": "fold12"}, ValueError, "fold 12 is out of range"),
        ({"n_demos": 6, "demo_root": "x"}, ValueError, "n_demos must be between 0 and 5"),
        ({"n_demos": 1}, ValueError, "not in LeRobot's cache .* HF_HUB_OFFLINE=1 forbids downloading"),
    ],
)
def test_bad_config_is_a_clear_error(kwargs, error, message):
    with pytest.raises(error, match=message):
        DcrlMetaworldEnvConfig(**kwargs)


def test_missing_dataset_root_is_a_clear_error(tmp_path):
    config = DcrlMetaworldEnvConfig(task="reach", n_demos=1, demo_root=str(tmp_path / "nowhere"))
    with pytest.raises(FileNotFoundError, match=r"no LeRobot dataset at .*nowhere"):
        make_envs(config, n_envs=1)
    assert not (tmp_path / "nowhere").exists()  # nothing created, no Hub attempt


def test_more_demonstrations_than_stored_names_the_task(exported_root):
    config = DcrlMetaworldEnvConfig(task="reach", n_demos=EXPORT_EPISODES + 1, demo_root=str(exported_root))
    with pytest.raises(ValueError, match="task 'reach-v3' has 2 demonstration"):
        make_envs(config, n_envs=1)


def test_task_without_demonstrations_names_the_task(exported_root):
    assert "drawer-close-v3" not in EXPORT_TASKS
    config = DcrlMetaworldEnvConfig(task="drawer-close", n_demos=1, demo_root=str(exported_root))
    with pytest.raises(ValueError, match="task 'drawer-close-v3' has 0 demonstration"):
        make_envs(config, n_envs=1)


def test_demonstration_dropout_removes_that_fraction_of_steps_in_order(exported_root):
    from lerobot_dcrl.demos.collection import DemonstrationCollection, drop_steps

    demos = np.zeros((2, 10, 1), dtype=np.float32)
    demos[0, :9, 0], demos[1, :3, 0] = np.arange(1, 10), np.arange(1, 4)
    dropped = drop_steps(DemonstrationCollection(demos, np.array([9, 3])), 0.66, np.random.default_rng(0))
    np.testing.assert_array_equal(dropped.lengths, [3, 1])  # 9 - round(5.94), 3 - round(1.98)
    kept = dropped.demos[0, :3, 0]
    assert set(kept) <= set(range(1, 10)) and np.all(np.diff(kept) > 0) and not dropped.demos[0, 3:].any()

    kwargs = {"n_demos": 2, "demo_root": str(exported_root), "render_frames": False}
    full, _ = make_env_with_demonstrations(METAWORLD, "push-v3", **kwargs).reset(seed=3)
    thinned, _ = make_env_with_demonstrations(METAWORLD, "push-v3", demo_dropout=0.33, **kwargs).reset(seed=3)
    expected = full["demo_lengths"] - np.round(0.33 * full["demo_lengths"]).astype(int)
    np.testing.assert_array_equal(thinned["demo_lengths"], expected)
    with pytest.raises(ValueError, match="demo_dropout must be in"):
        make_env_with_demonstrations(METAWORLD, "push-v3", demo_dropout=1.0, **kwargs)


def _first_states(envs, group_task):
    group, task_id = group_task
    observation, _ = envs[group][task_id].reset(seed=[0])
    observation = raw(observation)
    lengths = observation["demo_lengths"][0]
    return [demo[0, :39] for demo in observation["demos"][0][: len(lengths)]]


def test_the_other_condition_shows_demonstrations_of_an_unrelated_task_of_the_split(exported_root):
    """``demos_of=other``: the reach env gets push demonstrations and the push env reach ones (the only family
    derangement of two tasks of different families); ``own`` keeps each task's own."""
    stored = {task: [ep[0, :39] for ep in _stored_episodes(exported_root, task)] for task in EXPORT_TASKS}
    for demos_of, expected in (("own", {"reach-v3": "reach-v3", "push-v3": "push-v3"}),
                               ("other", {"reach-v3": "push-v3", "push-v3": "reach-v3"})):  # fmt: skip
        config = DcrlMetaworldEnvConfig(task=",".join(EXPORT_TASKS), n_demos=1, demo_root=str(exported_root),
                                        demos_of=demos_of, render_frames=False)  # fmt: skip
        envs = make_envs(config, n_envs=1)
        tasks = [
            (group, i, task) for group, names in config.task_groups().items() for i, task in enumerate(names)
        ]
        for group, i, task in tasks:
            (first,) = _first_states(envs, (group, i))
            assert any(np.array_equal(first, s) for s in stored[expected[task]]), (demos_of, task)
        for suite in envs.values():
            for env in suite.values():
                env.close()
    with pytest.raises(ValueError, match="1 families"):
        DcrlMetaworldEnvConfig(task="reach-v3", n_demos=1, demo_root=str(exported_root), demos_of="other")
    with pytest.raises(ValueError, match="1 families"):  # one family: no unrelated task to show
        DcrlMetaworldEnvConfig(task="reach-v3,reach-wall-v3", n_demos=1, demo_root=str(exported_root),
                               demos_of="other")  # fmt: skip
    with pytest.raises(ValueError, match="demos_of must be one of"):
        DcrlMetaworldEnvConfig(task="reach-v3", demos_of="shifted")


def test_the_other_condition_on_the_mazes(maze_root):
    """``demos_of=other`` on the mazes (every maze its own family): through LeRobot's env factory, the MAP01 env's
    demonstration is one of MAP51's stored episodes and MAP51's one of MAP01's, step for step; ``own`` keeps each
    maze's own."""
    from lerobot_dcrl.envs.configs import DcrlMazeEnvConfig
    from lerobot_dcrl.envs.maze.generator import task_description
    from tests.conftest import MAZE_REPO_ID

    dataset = LeRobotDataset(MAZE_REPO_ID, root=maze_root)
    frames = dataset.hf_dataset.with_format("numpy")[:]
    states, episodes, task_index = (
        np.asarray(frames[k]) for k in ("observation.state", "episode_index", "task_index")
    )
    stored = {}
    for task in ("MAP01", "MAP51"):
        rows = task_index == int(dataset.meta.tasks.loc[task_description(task)]["task_index"])
        stored[task] = [states[rows & (episodes == e)][0] for e in np.unique(episodes[rows])]
    for demos_of, expected in (("own", {"MAP01": "MAP01", "MAP51": "MAP51"}),
                               ("other", {"MAP01": "MAP51", "MAP51": "MAP01"})):  # fmt: skip
        config = DcrlMazeEnvConfig(task="MAP01,MAP51", n_demos=1, demo_repo_id=MAZE_REPO_ID,
                                   demo_root=str(maze_root), demos_of=demos_of)  # fmt: skip
        envs = make_envs(config, n_envs=1)
        for group, names in config.task_groups().items():
            for i, task in enumerate(names):
                observation = raw(envs[group][i].reset(seed=[0])[0])
                first = observation["demos"][0][0][0, : states.shape[1]]
                assert any(np.array_equal(first, s) for s in stored[expected[task]]), (demos_of, task)
                if demos_of == "other":
                    assert not any(np.array_equal(first, s) for s in stored[task]), task
        for suite in envs.values():
            for env in suite.values():
                env.close()


def test_evaluate_actions_of_an_empty_history_is_a_clear_error():
    import numpy as np

    from lerobot_dcrl.configuration_dcrl import DcrlConfig
    from lerobot_dcrl.demos.training import TrainingBatch
    from lerobot_dcrl.modeling_dcrl import DcrlPolicy

    config = DcrlConfig(device="cpu", use_paper_state=False, max_demos=1)
    config.input_features = {"observation.state": PolicyFeature(type=FeatureType.STATE, shape=(39,))}
    config.output_features = {"action": PolicyFeature(type=FeatureType.ACTION, shape=(4,))}
    empty = TrainingBatch(np.zeros((2, 43), np.float32), np.array([[2]]), np.zeros((0, 39), np.float32),
                          np.zeros((0, 4), np.float32), np.array([0]))  # fmt: skip
    with pytest.raises(ValueError, match="every history needs at least one step"):
        DcrlPolicy(config).evaluate_actions(empty)


def test_a_dataset_of_the_other_benchmark_names_the_state_size_not_a_count(maze_root):
    config = DcrlMetaworldEnvConfig(task="reach-v3", n_demos=1, demo_root=str(maze_root))
    with pytest.raises(ValueError, match="has 7-dim states, but this benchmark's states are 39-dim"):
        make_envs(config, n_envs=1)


def test_demonstrations_by_repo_id_come_from_lerobots_cache_and_offline_is_a_clear_error(
    maze_root, tmp_path, monkeypatch
):
    """--env.demo_repo_id without --env.demo_root: LeRobot's cache of that Hub dataset (downloaded when online);
    with HF_HUB_OFFLINE=1 and nothing cached, one line saying so, before any env starts."""
    import shutil

    from lerobot.utils import constants

    from lerobot_dcrl.envs.configs import DcrlMazeEnvConfig

    monkeypatch.setattr(constants, "HF_LEROBOT_HOME", tmp_path)
    with pytest.raises(ValueError, match=r"'user/mazes' are not in LeRobot's cache .* HF_HUB_OFFLINE=1"):
        DcrlMazeEnvConfig(task="MAP01", n_demos=1, demo_repo_id="user/mazes")
    shutil.copytree(maze_root, tmp_path / "user" / "mazes")
    config = DcrlMazeEnvConfig(task="MAP01", n_demos=1, demo_repo_id="user/mazes")
    assert config.demo_root == str(tmp_path / "user" / "mazes")
    env = make_envs(config, n_envs=1)["MAP01"][0]
    observation, _ = env.reset(seed=0)
    env.close()
    observation = raw(observation)
    assert observation["demo_lengths"].shape == (1, 1) and observation["demo_lengths"][0, 0] > 0
