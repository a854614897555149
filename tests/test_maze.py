"""The navigation benchmark: generated mazes, the VizDoom env, its reward, the planner expert, its errors."""

import json
from pathlib import Path

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from datasets_build.maze_planner import MazePlannerExpert
from lerobot_dcrl.envs.benchmarks import MAZE
from lerobot_dcrl.envs.configs import DcrlMazeEnvConfig
from lerobot_dcrl.envs.demonstrations import make_env_with_demonstrations
from lerobot_dcrl.envs.maze import generator
from lerobot_dcrl.envs.maze.maze_env import (
    GOAL_BONUS,
    GOAL_RADIUS,
    PLAYER_RADIUS,
    WALL_PENALTY,
    DcrlMazeEnv,
    navigation_reward,
    task_description,
)
from lerobot_dcrl.envs.maze.render import draw_maze
from lerobot_dcrl.evaluation.paired import Claim, find_claim
from tests.conftest import MAZE_REPO_ID
from tests.lerobot_envs import env_actions, make_envs, raw


def test_sixty_distinct_connected_mazes_equal_to_the_committed_layouts():
    generated = generator.generate_mazes()
    assert len(generated) == 60 and len(set(generated)) == 60
    assert all(generator.is_connected(set(walls)) for walls in generated)
    assert generated == generator.generate_mazes()  # deterministic
    committed = json.loads(generator.LAYOUTS_FILE.read_text())
    assert generator.layouts_to_json(generated) == committed
    assert generator.resolve_map_groups("train,test")["test"] == [f"MAP{i}" for i in range(51, 61)]


def test_deleting_any_remaining_wall_was_not_needed():
    """Generation stops as soon as the maze is connected: putting back the last deleted wall disconnects it."""
    for walls in generator.generate_mazes()[:10]:
        removed = [e for e in generator.interior_edges() if e not in walls]
        assert any(not generator.is_connected(set(walls) | {edge}) for edge in removed)


def test_reward_terms():
    assert navigation_reward(100.0, 90.0, 50.0) == pytest.approx(10.0)
    assert navigation_reward(100.0, 90.0, 10.0) == pytest.approx(10.0 - WALL_PENALTY)
    assert navigation_reward(70.0, 60.0, 50.0) == pytest.approx(10.0 + GOAL_BONUS)


@pytest.fixture
def maze_env():
    env = DcrlMazeEnv("MAP01")
    yield env
    env.close()


def test_passes_the_env_checker_and_seeded_resets_reproduce(maze_env):
    check_env(maze_env, skip_render_check=True)
    first = maze_env.reset(seed=5)[0]["agent_pos"]
    other = maze_env.reset(seed=6)[0]["agent_pos"]
    again = maze_env.reset(seed=5)[0]["agent_pos"]
    np.testing.assert_array_equal(first, again)
    assert not np.allclose(first, other)
    _, _, vx, vy, gx, gy, angle = first
    assert (vx, vy) == (0, 0) and 0 <= angle < 360 and 0 < gx < 800 and 0 < gy < 800


def test_wall_penalty_and_goal_bonus_on_hand_placed_states(maze_env):
    maze_env.reset(seed=0)
    maze_env.start_episode(
        np.array([783.0, 300.0]), np.array([400.0, 100.0]), 0.0
    )  # 17 units from the east wall
    _, reward, terminated, _, info = maze_env.step(0)
    assert info["distance_to_wall"] < 20 and reward < -WALL_PENALTY + 5 and not terminated
    maze_env.start_episode(
        np.array([400.0, 180.0]), np.array([400.0, 100.0]), 270.0
    )  # 80 north of the goal, facing it
    for _ in range(10):
        _, reward, terminated, _, info = maze_env.step(0)
        if terminated:
            break
    assert terminated and info["is_success"] and reward > GOAL_BONUS


def test_planner_expert_succeeds_and_success_terminates(maze_env):
    expert = MazePlannerExpert("MAP01")
    for seed in range(5):
        obs, _ = maze_env.reset(seed=seed)
        for _ in range(maze_env._max_episode_steps):
            obs, _, terminated, truncated, info = maze_env.step(expert.act(obs["agent_pos"]))
            if terminated or truncated:
                break
        assert terminated and info["is_success"]


def test_top_down_render_shows_walls_agent_and_demonstration_weights(maze_env):
    maze_env.reset(seed=1)
    frame = maze_env.render()
    assert frame.shape == (256, 256, 3) and frame.dtype == np.uint8 and frame.std() > 0
    demo = np.stack([np.linspace(100, 700, 20), np.full(20, 100.0)], axis=1)
    weighted = draw_maze(maze_env.maze, 128, demonstrations=[demo], weights=[np.linspace(0, 1, 20)])
    plain = draw_maze(maze_env.maze, 128)
    assert weighted.shape == (128, 128, 3) and (weighted != plain).any()


def test_async_vector_envs_run_one_vizdoom_per_process():
    envs = make_envs(DcrlMazeEnvConfig(task="MAP02"), n_envs=2, use_async_envs=True)
    vec = envs["MAP02"][0]
    obs, _ = vec.reset(seed=[0, 1])
    obs = raw(obs)
    assert obs["agent_pos"].shape == (2, 7) and not np.allclose(obs["agent_pos"][0], obs["agent_pos"][1])
    obs, reward, *_ = vec.step(env_actions(np.array([0, 2]), discrete=True))
    assert reward.shape == (2,)
    vec.close()


def test_exported_maze_demonstrations_reach_the_env(maze_root):
    env = make_env_with_demonstrations(
        MAZE, "MAP51", n_demos=2, demo_repo_id=MAZE_REPO_ID, demo_root=str(maze_root)
    )
    obs, _ = env.reset(seed=0)
    assert obs["demos"].shape == (2, 300, 8)  # 7-dim state + the action index
    lengths = obs["demo_lengths"]
    actions = obs["demos"][0, : lengths[0], 7]
    assert set(np.unique(actions)) <= {0.0, 1.0, 2.0, 3.0}
    env.close()


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [({"task": "MAP61"}, "unknown maze 'MAP61'"), ({"task": "maze1"}, "unknown maze 'maze1'")],
)
def test_unknown_maps_are_clear_errors(kwargs, message):
    with pytest.raises(ValueError, match=message):
        DcrlMazeEnvConfig(**kwargs)


def test_a_metaworld_dataset_is_refused_for_mazes(exported_root):
    with pytest.raises(ValueError, match="39-dim states, but this benchmark's states are 7-dim"):
        make_env_with_demonstrations(MAZE, "MAP01", n_demos=1, demo_root=str(exported_root))


def test_maze_task_strings_are_distinct():
    assert len({task_description(m) for m in generator.map_names()}) == 60


def test_each_maze_draws_its_own_starts_and_solved_starts_come_at_the_geometric_rate():
    """The seed is mixed with the maze: the same seed gives other starts and goals in other mazes (the free
    space is the same square in every maze), the same (seed, maze) the same episode, and episodes that start
    within the goal radius are as rare as independent uniform draws make them, not shared by every maze."""
    seeds = range(400)
    solved: dict[str, set[int]] = {}
    first: dict[str, np.ndarray] = {}
    for task in ("MAP01", "MAP02"):
        env = DcrlMazeEnv(task)
        for seed in seeds:
            observation, info = env.reset(seed=seed)
            if seed == 0:
                first[task] = observation["agent_pos"]
            if info["is_success"]:
                solved.setdefault(task, set()).add(seed)
        np.testing.assert_array_equal(env.reset(seed=0)[0]["agent_pos"], first[task])
        env.close()
    assert not np.allclose(first["MAP01"][:2], first["MAP02"][:2])
    rng, maze = np.random.default_rng(0), generator.mazes()["MAP01"]
    clearance = PLAYER_RADIUS + 1.0
    draws = [
        np.linalg.norm(maze.sample_free_point(rng, clearance + 1.0) - maze.sample_free_point(rng, clearance))
        for _ in range(4000)
    ]
    rate = float(np.mean(np.array(draws) < GOAL_RADIUS))  # about 2%
    for task in ("MAP01", "MAP02"):
        assert abs(len(solved.get(task, ())) / len(seeds) - rate) < 0.03
    assert len(solved.get("MAP01", set()) & solved.get("MAP02", set())) <= 2  # independent, not shared


def test_engines_started_side_by_side_create_nothing_in_the_working_directory(tmp_path, monkeypatch):
    """VizDoom creates ``./_vizdoom`` when it generates a config, as it does when it reads a shared config
    another engine is rewriting; each engine's own seeded config leaves the working directory empty."""
    from concurrent.futures import ThreadPoolExecutor

    from lerobot_dcrl.envs.maze.maze_env import make_doom_game

    cwd = tmp_path / "cwd"
    cwd.mkdir()
    monkeypatch.setenv("DCRL_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.chdir(cwd)
    configs, kept_seeded_paths = [], []

    def open_and_close(_):
        for _ in range(4):
            game = make_doom_game("MAP01")
            config = Path(game.get_doom_config_path())
            game.close()  # the engine rewrites its config as it closes
            configs.append(config)
            kept_seeded_paths.append("./_vizdoom" not in config.read_text())
            del game  # its config's folder goes with it

    with ThreadPoolExecutor(4) as pool:
        list(pool.map(open_and_close, range(4)))
    assert list(cwd.iterdir()) == []
    assert all(kept_seeded_paths)  # each engine kept its seeded paths
    assert len(set(configs)) == len(configs) == 16  # no config shared between engines
    assert not any(config.parent.exists() for config in configs)  # nor left behind


def test_the_planner_baseline_reaches_the_goal_on_every_seed_of_a_maze():
    from datasets_build.maze_baselines import evaluate_baseline

    result = evaluate_baseline("planner", ["MAP51"], 8, 1000, progress=False)["MAP51"]
    assert result["outcomes"]["success"] == [1.0] * 8 and result["outcomes"]["seed"] == list(
        range(1000, 1008)
    )
    assert 0 < result["steps_to_goal"] < 300


def test_the_committed_greedy_baseline_is_reproduced_episode_by_episode():
    """The greedy controller on the committed result's first maze and seeds: the same outcome in every episode
    (VizDoom and the controller are deterministic); the random baseline's generator follows the seed."""
    from datasets_build.maze_baselines import BASELINES, evaluate_baseline

    committed = json.loads((Path(__file__).parent.parent / "results" / "maze_baselines.json").read_text())
    task, stored = "MAP51", committed["baselines"]["greedy"]["per_task"]["MAP51"]["outcomes"]
    measured = evaluate_baseline("greedy", [task], 10, committed["seed"], progress=False)[task]["outcomes"]
    for column in ("seed", "success", "episode_length"):
        assert measured[column] == stored[column][:10], column
    np.testing.assert_allclose(measured["return"], stored["return"][:10], rtol=1e-6)
    first, second = BASELINES["random"]("MAP51"), BASELINES["random"]("MAP51")
    first.begin(7), second.begin(7)
    observation = np.zeros(7, dtype=np.float32)
    assert [int(first.act(observation)[0]) for _ in range(20)] == [
        int(second.act(observation)[0]) for _ in range(20)
    ]


def test_a_hidden_goal_task_keeps_its_goal_out_of_the_state_and_the_same_in_every_episode():
    from lerobot_dcrl.envs.maze.maze_env import fixed_goal

    assert generator.resolve_maps("test_goals") == [f"MAP{i}:g{k}" for k in range(5) for i in range(51, 61)]
    assert generator.task_description("MAP51:g3") == "Navigate maze MAP51 to its goal 3"
    with pytest.raises(ValueError, match="hidden-goal task"):
        generator.resolve_maps("MAP51:g9")
    env = DcrlMazeEnv("MAP51:g3")
    goal = fixed_goal(generator.mazes()["MAP51"], 3)
    starts = []
    for seed in range(4):
        observation, _ = env.reset(seed=seed)
        assert np.all(observation["agent_pos"][4:6] == 0)  # the goal is not in the state
        np.testing.assert_allclose(env._goal, goal)  # but it is the task's, whatever the episode
        starts.append(tuple(observation["agent_pos"][:2]))
    assert len(set(starts)) == 4
    assert np.linalg.norm(fixed_goal(generator.mazes()["MAP51"], 4) - goal) > 1.0
    shown, _ = DcrlMazeEnv("MAP51").reset(seed=0)
    assert np.any(shown["agent_pos"][4:6] != 0)  # the paper's variant is unchanged
    env.close()


def test_hidden_goal_demonstrations_end_at_their_tasks_goal_and_other_goal_shows_the_next(tmp_path):
    from datasets_build.export import ExportSettings, export_dataset
    from lerobot_dcrl.envs.configs import next_goal_task
    from lerobot_dcrl.envs.maze.maze_env import fixed_goal

    tasks = ["MAP51:g0", "MAP51:g1"]
    root = export_dataset(tasks, tmp_path / "goals", ExportSettings(episodes=2, benchmark="maze", expert="planner"),
                          MAZE_REPO_ID)  # fmt: skip
    maze = generator.mazes()["MAP51"]
    assert next_goal_task("MAP51:g0") == "MAP51:g1" and next_goal_task("MAP51:g4") == "MAP51:g0"
    for task, demo_task in (("MAP51:g0", "MAP51:g0"), ("MAP51:g0", next_goal_task("MAP51:g0"))):
        env = make_env_with_demonstrations(
            MAZE, task, n_demos=2, demo_repo_id=MAZE_REPO_ID, demo_root=str(root), demo_task=demo_task
        )
        observation, _ = env.reset(seed=5)
        demos, lengths = observation["demos"], observation["demo_lengths"]
        for demo, length in zip(demos, lengths, strict=True):
            end = demo[length - 1, :2]
            assert np.all(demo[:length, 4:6] == 0)  # the demonstrations hide the goal too
            assert np.linalg.norm(end - fixed_goal(maze, int(demo_task[-1]))) < generator.GOAL_RADIUS + 30
        env.close()


@pytest.mark.slow
def test_the_maze_study_runs_both_policies_on_the_hidden_goal_variant_and_decides_its_claims(
    tmp_path, monkeypatch
):
    """``maze_few_shot`` at the smoke scale on the hidden-goal variant: the export by the planner (with the control
    tasks' demonstrations), DCBC+MT and the no-demonstration BC trained with the egocentric input, each policy's
    action selection chosen on the training tasks (the higher success of the two, ties to mode) and used for all
    its held-out cells, every condition on the protocol's seeds with its episodes, the claims decided by the rule;
    a second run evaluates nothing again."""
    from lerobot_dcrl.experiments import stages
    from lerobot_dcrl.experiments.studies import maze_few_shot

    args = ["--scale=smoke", "--variants=[hidden_goal]", "--policies=[dcbc_mt,no_demo_bc]",
            f"--work_root={tmp_path / 'work'}", f"--results={tmp_path / 'maze_few_shot'}"]  # fmt: skip
    maze_few_shot.main(args)
    report = json.loads((tmp_path / "maze_few_shot.json").read_text())
    rows = [r for r in report["rows"] if r["task"] != "all"]
    for policy in ("dcbc_mt", "no_demo_bc"):
        config = tmp_path / "work" / "maze_hidden_goal_smoke" / "train"
        name = "dcrl_bc" if policy == "dcbc_mt" else "no_demonstration_bc"
        saved = json.loads(
            (config / name / "checkpoints" / "last" / "pretrained_model" / "config.json").read_text()
        )
        assert saved["state_features"] == "maze_egocentric" and saved["max_demos"] == (
            5 if policy == "dcbc_mt" else 0
        )
        train = {r["action_selection"]: r["success"] for r in report["rows"]
                 if r["policy"] == policy and r["split"] == "train" and r["task"] == "all"}  # fmt: skip
        chosen = "sample" if train["sample"] > train["mode"] else "mode"
        test = [r for r in rows if r["policy"] == policy and r["split"] == "test"]
        assert test and {r["action_selection"] for r in test} == {chosen}
    conditions = {(r["demos"], r["n"]) for r in rows if r["policy"] == "dcbc_mt" and r["split"] == "test"}
    assert conditions == {("own", 1), ("own", 3), ("own", 5), ("other", 3), ("other_goal", 3), ("none", 0)}
    assert all(r["outcomes"]["seed"] == [1000, 1001] for r in rows if r["split"] == "test")
    assert all(":g" in r["task"] for r in rows)  # (maze, goal) tasks
    claims = [Claim.from_json(c) for c in report["claims"]]
    assert find_claim(claims, "hg_own1_beats_other_goal3", policy="dcbc_mt").verdict in (
        "holds",
        "contradicted",
        "unresolved",
    )
    assert (
        find_claim(claims, "hg_own1_beats_other3", policy="dcrl").verdict == "not measured"
    )  # not trained here
    assert (tmp_path / "maze_few_shot.png").stat().st_size > 5000

    monkeypatch.setattr(stages, "run", lambda *a, **k: pytest.fail("trained or exported again"))
    monkeypatch.setattr(
        "lerobot_dcrl.evaluation.protocol.run_protocol", lambda *a: pytest.fail("evaluated again")
    )
    maze_few_shot.main(args)


def test_the_maze_studys_claims_are_the_registered_ones():
    """Every claim the maze study decides carries an id of ``results/preregistered/maze_few_shot.json`` for its
    variant, and every registered claim is decided (``not measured`` without cells)."""
    import json

    from lerobot_dcrl.experiments.studies.maze_few_shot import PREREGISTERED, VARIANTS, claims_of

    registered = json.loads((Path(__file__).resolve().parent.parent / PREREGISTERED).read_text())["claims"]
    for name, variant in VARIANTS.items():
        decided = claims_of(variant, [])
        assert {c.id for c in decided} == {c["id"] for c in registered if c["variant"] == name}, name
        assert all(c.verdict == "not measured" and c.details.get("target_met") is None for c in decided)
        assert all(c.registered for c in decided)  # each under its id for each of its registered policies:
        assert {(c.id, c.details["policy"]) for c in decided} == {
            (c["id"], policy) for c in registered if c["variant"] == name for policy in c["policies"]
        }


def test_the_maze_claims_pair_every_episode_of_a_hidden_goal_task_by_its_task_and_seed():
    """A hidden-goal maze's goals run on the same seeds: the McNemar test pairs episodes by (task, seed), so every
    episode counts (pooling a maze's goals first kept one episode a seed), and the sign test runs over the mazes."""
    from lerobot_dcrl.evaluation.protocol import task_summary
    from lerobot_dcrl.evaluation.results import TaskResult
    from lerobot_dcrl.experiments.studies.maze_few_shot import Cell, claim

    def cell(demos: str, success: list[float]) -> Cell:
        seeds = [1000, 1001, 1002, 1003]
        per_task = {}
        for i, task in enumerate(["MAP51:g0", "MAP51:g1", "MAP52:g0", "MAP52:g1"]):
            s = success[4 * i : 4 * i + 4]
            per_task[task] = TaskResult.from_json(task_summary({"seed": seeds, "success": s, "return": s,
                                                                "discounted_return": s, "solved_at_first_step": [0.0] * 4}))  # fmt: skip
        return Cell("hidden_goal", "test", "dcbc_mt", demos, 1, "sample", per_task)

    decided = claim(
        "hg_x", "dcbc_mt", "own beats other", [cell("own", [1.0] * 16)], [cell("other", [0.0] * 16)]
    )
    assert (decided.a_ahead, decided.b_ahead) == (16, 0)  # all 16 episodes, not 4 seeds x 2 mazes
    assert (decided.tasks, decided.tasks_a_ahead, decided.tasks_b_ahead) == (
        2,
        2,
        0,
    )  # the two mazes
