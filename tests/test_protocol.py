"""The evaluation protocol (supplementary 3.2): its statistics by hand, and its numbers against lerobot-eval's."""

import json
import sys

import numpy as np
import pytest
import torch

from lerobot_dcrl.evaluation.protocol import across_tasks, rollout_metrics, task_summary
from tests.cli import lerobot_eval, lerobot_train, run_cli
from tests.conftest import MAZE_REPO_ID


def test_episode_metrics_stop_at_the_first_done():
    data = {  # two episodes of one rollout batch; the first ends at step 1, the second runs out the batch
        "reward": torch.tensor([[1.0, 2.0, 5.0], [0.5, 0.5, 0.5]]),
        "done": torch.tensor([[False, True, True], [False, False, False]]),
        "success": torch.tensor([[False, True, False], [False, False, False]]),
    }
    metrics = rollout_metrics(data, gamma=0.5)
    np.testing.assert_allclose(metrics["discounted_return"], [1.0 + 0.5 * 2.0, 0.5 + 0.25 + 0.125])
    np.testing.assert_allclose(metrics["return"], [3.0, 1.5])
    np.testing.assert_array_equal(metrics["success"], [1.0, 0.0])
    np.testing.assert_array_equal(metrics["solved_at_first_step"], [0.0, 0.0])
    data["success"][1, 0] = True  # a start within the goal radius: solved at the first step, the floor
    np.testing.assert_array_equal(rollout_metrics(data, gamma=0.5)["solved_at_first_step"], [0.0, 1.0])


def test_per_task_and_across_task_statistics():
    floor = [0, 0, 0, 0]
    a = task_summary({"success": [1, 0, 1, 0], "discounted_return": [2, 4, 2, 4], "return": [1, 1, 1, 1],
                      "solved_at_first_step": [1, 0, 0, 0]})  # fmt: skip
    b = task_summary({"success": [1, 1, 1, 1], "discounted_return": [0, 0, 6, 6], "return": [3, 3, 3, 3],
                      "solved_at_first_step": floor})  # fmt: skip
    assert a["success"]["mean"] == 0.5 and a["success"]["std"] == 0.5 and a["episodes"] == 4
    assert a["discounted_return"] == {"mean": 3.0, "std": 1.0}
    low, high = a["success"]["ci95"]  # Wilson, 2 of 4: about [0.15, 0.85]
    assert low == pytest.approx(0.150, abs=1e-3) and high == pytest.approx(0.850, abs=1e-3)
    overall = across_tasks({"a": a, "b": b})
    success = overall["success"]
    assert success["mean_of_means"] == 0.75 and success["mean_of_stds"] == 0.25 and overall["episodes"] == 8
    assert success["ci95"][0] < 0.75 < success["ci95"][1]  # pooled: 6 of 8
    assert overall["solved_at_first_step"]["mean_of_means"] == 0.125
    assert overall["discounted_return"] == {"mean_of_means": 3.0, "mean_of_stds": 2.0}
    assert overall["return"] == {"mean_of_means": 2.0, "mean_of_stds": 0.0}


@pytest.fixture(scope="module")
def maze_checkpoint(maze_root, tmp_path_factory):
    output = tmp_path_factory.mktemp("protocol") / "train"
    return lerobot_train(MAZE_REPO_ID, maze_root, output, "--policy.use_paper_state=false")


@pytest.mark.slow
def test_protocol_numbers_are_lerobot_evals_and_a_rerun_resumes(maze_checkpoint, maze_root, tmp_path):
    env_args = ["--env.type=dcrl_maze", "--env.task=MAP01,MAP51", f"--env.demo_root={maze_root}",
                "--env.episode_length=40", "--env.render_size=32"]  # fmt: skip
    protocol = [sys.executable, "-m", "lerobot_dcrl.evaluation.protocol", f"--policy.path={maze_checkpoint}",
                *env_args, "--n_demos=[1,2]", "--eval.n_episodes=2", "--eval.batch_size=2", f"--output_dir={tmp_path}"]  # fmt: skip
    done = run_cli(protocol)
    printed = done.stdout
    results = json.loads((tmp_path / "protocol.json").read_text())
    assert sorted(results["per_n"]) == ["1", "2"] and "| 2 |" in printed
    assert (
        "(n, task) pairs: 100%" in done.stderr and "4/4" in done.stderr and "8/8" in done.stderr
    )  # the bars
    for per_n in results["per_n"].values():
        assert sorted(per_n["per_task"]) == ["MAP01", "MAP51"]
        assert set(per_n["across_tasks"]) == {"success", "discounted_return", "return", "solved_at_first_step",
                                              "episodes"}  # fmt: skip
        assert len(per_n["across_tasks"]["success"]["ci95"]) == 2

    from lerobot_dcrl.evaluation.protocol import policy_fingerprint

    assert results["settings"]["policy_sha256"] == policy_fingerprint(maze_checkpoint)  # what it measured
    info = lerobot_eval(
        maze_checkpoint, tmp_path / "eval", *env_args, "--env.n_demos=2", "--env.render_size=32"
    )
    for task in info["per_task"]:
        ours = results["per_n"]["2"]["per_task"][task["task_group"]]
        assert ours["return"]["mean"] == pytest.approx(np.mean(task["metrics"]["sum_rewards"]), abs=1e-4)
        assert ours["success"]["mean"] == pytest.approx(np.mean(task["metrics"]["successes"]))
        # every episode's outcome, by seed, is lerobot-eval's episode of the same seed (paired comparisons)
        outcomes = ours["outcomes"]
        assert outcomes["seed"] == [1000, 1001] and set(outcomes) == {"seed", "success", "discounted_return",
                                                                        "return", "solved_at_first_step"}  # fmt: skip
        assert outcomes["return"] == pytest.approx(task["metrics"]["sum_rewards"], abs=1e-4)
        assert outcomes["success"] == pytest.approx([float(s) for s in task["metrics"]["successes"]])

    # the experiments' in-process path: the config built from the same flags evaluates the same episodes
    from lerobot_dcrl.evaluation.protocol import protocol_config, run_protocol

    flags = [*protocol[4:-1], f"--output_dir={tmp_path / 'in_process'}"]
    assert run_protocol(protocol_config(maze_checkpoint, flags))["per_n"] == results["per_n"]

    before = (tmp_path / "protocol.json").stat().st_mtime_ns
    run_cli(protocol)  # every (n, task) pair is done: nothing is evaluated again
    assert json.loads((tmp_path / "protocol.json").read_text())["per_n"] == results["per_n"]
    assert (tmp_path / "protocol.json").stat().st_mtime_ns == before


def test_results_of_another_checkpoint_are_neither_resumed_nor_reused(tmp_path, monkeypatch):
    """A protocol.json records the sha256 of the weights it measured; resuming it (``run_protocol``) or reusing it
    as a cached cell (``stages.protocol``) with another checkpoint is refused in one line, before anything runs and
    without touching the file; the same weights, or a file older than the fingerprint, go on."""
    import hashlib
    from pathlib import Path

    from lerobot_dcrl.envs.benchmarks import MAZE
    from lerobot_dcrl.evaluation.protocol import policy_fingerprint, protocol_config, run_protocol
    from lerobot_dcrl.experiments import stages

    checkpoint = Path(__file__).parent.parent / "pretrained" / "dcrl_maze_cpu"
    fingerprint = policy_fingerprint(checkpoint)
    assert fingerprint == hashlib.sha256((checkpoint / "model.safetensors").read_bytes()).hexdigest()
    assert policy_fingerprint("lerobot/some_hub_id") is None  # nothing local to compare
    stored = tmp_path / "protocol.json"
    flags = ["--env.type=dcrl_maze", "--env.task=MAP51", "--n_demos=[0]", f"--output_dir={tmp_path}"]
    ran = []
    monkeypatch.setattr(stages, "run", lambda *a, **k: ran.append(a))
    budget = stages.EvalBudget(episodes=1, batch_size=1)
    for recorded, refused in (("0" * 64, True), (fingerprint, False), (None, False)):
        settings = {} if recorded is None else {"policy_sha256": recorded}
        stored.write_text(json.dumps({"per_n": {}, "settings": settings}))
        before = stored.read_bytes()
        if refused:
            with pytest.raises(
                ValueError,
                match=r"protocol.json holds results of another checkpoint \(weights sha256 000000000000\.\.\., this one's ",
            ):
                run_protocol(protocol_config(checkpoint, flags))
            with pytest.raises(ValueError, match="holds results of another checkpoint"):
                stages.protocol(MAZE, checkpoint, None, ["MAP51"], [0], tmp_path, budget)
            assert stored.read_bytes() == before and not ran
        else:
            stages.protocol(MAZE, checkpoint, None, ["MAP51"], [0], tmp_path, budget)  # not complete: it runs
            assert len(ran) == 1
            ran.clear()


def test_a_policy_is_required(maze_root):
    from lerobot_dcrl.envs.configs import DcrlMazeEnvConfig
    from lerobot_dcrl.evaluation.protocol import ProtocolConfig, run_protocol

    with pytest.raises(ValueError, match="give the policy to evaluate"):
        run_protocol(ProtocolConfig(env=DcrlMazeEnvConfig(task="MAP51")))


def test_in_process_evaluations_take_policy_overrides_of_the_checkpoint(tmp_path):
    """``protocol_config`` (the experiments' in-process ``lerobot-dcrl-eval``) applies ``--policy.*`` flags to the
    checkpoint's config, as the command does; the rest of the flags configure the protocol."""
    from pathlib import Path

    from lerobot_dcrl.evaluation.protocol import protocol_config

    checkpoint = Path(__file__).parent.parent / "pretrained" / "dcrl_maze_cpu"
    flags = ["--env.type=dcrl_maze", "--env.task=MAP51", "--n_demos=[1]", f"--output_dir={tmp_path}"]
    assert protocol_config(checkpoint, flags).policy.action_selection == "mode"  # the checkpoint's (default)
    cfg = protocol_config(checkpoint, [*flags, "--policy.action_selection=sample"])
    assert cfg.policy.action_selection == "sample" and cfg.n_demos == [1] and cfg.env.task == "MAP51"
    assert cfg.policy.pretrained_path == checkpoint


@pytest.mark.slow
def test_each_tasks_envs_are_closed_once_the_task_is_evaluated(
    maze_checkpoint, maze_root, tmp_path, monkeypatch
):
    """LeRobot's ``make_env`` builds the envs of every task of a split up front, each holding its simulator (a
    VizDoom game process per sub-env once played): the protocol closes a task's envs as soon as the task is
    evaluated, so that a 250-task evaluation does not keep 500 game processes alive to its end."""
    from lerobot_dcrl.evaluation import protocol

    flags = ["--env.type=dcrl_maze", "--env.task=MAP01,MAP51", f"--env.demo_root={maze_root}",
             "--env.episode_length=10", "--env.render_size=32", "--n_demos=[1]", "--eval.n_episodes=1",
             "--eval.batch_size=1", f"--output_dir={tmp_path}"]  # fmt: skip
    evaluated, open_before = [], []
    real = protocol.evaluate_task

    def watched(cfg, env, *args):
        open_before.append([not e.closed for e in evaluated])  # the earlier tasks' envs when this one starts
        evaluated.append(env)
        return real(cfg, env, *args)

    monkeypatch.setattr(protocol, "evaluate_task", watched)
    protocol.run_protocol(protocol.protocol_config(maze_checkpoint, flags))
    assert len(evaluated) == 2 and open_before == [[], [False]]
