"""The RL stage: PPO's pieces against hand-computed values, rollouts that act as evaluation does, the trainer
end to end through its CLI (from a lerobot-train checkpoint, to a checkpoint lerobot-eval loads), resume after
a kill, and clear errors for bad input."""

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
from lerobot.policies.act.configuration_act import ACTConfig
from safetensors.torch import load_file
from torch.distributions import Categorical, Normal

from datasets_build.export import DEFAULT_REPO_ID
from lerobot_dcrl.configuration_dcrl import DcrlConfig
from lerobot_dcrl.demos.dataset import DemonstrationBank
from lerobot_dcrl.envs.configs import DcrlMetaworldEnvConfig
from lerobot_dcrl.lerobot_compat import TRACKER
from lerobot_dcrl.rl.checkpoint import read_metrics
from lerobot_dcrl.rl.configuration_rl import TABLE_2, TABLE_2_FLAGS, PPOConfig, RLTrainConfig
from lerobot_dcrl.rl.envs import MultiTaskEnv, make_training_envs, tasks_of_sub_env
from lerobot_dcrl.rl.ppo import generalized_advantages, ppo_losses
from lerobot_dcrl.rl.rollout import RolloutEpisode, collect_round
from lerobot_dcrl.rl.trainer import make_rl_policy, pack_episodes
from tests.cli import BIN, lerobot_eval, lerobot_train, lock_held_elsewhere, run_cli


# -- PPO's pieces -------------------------------------------------------------------------------------------
def test_gae_matches_a_hand_computation():
    rewards, values = np.array([1.0, 0.0, 2.0]), np.array([0.5, 0.4, 0.3])
    gamma, lam, last_value = 0.9, 0.8, 0.2
    # deltas: r_t + gamma V_{t+1} - V_t
    d2 = 2.0 + 0.9 * 0.2 - 0.3  # 1.88
    d1 = 0.0 + 0.9 * 0.3 - 0.4  # -0.13
    d0 = 1.0 + 0.9 * 0.4 - 0.5  # 0.86
    a2 = d2
    a1 = d1 + 0.72 * a2
    a0 = d0 + 0.72 * a1
    got = generalized_advantages(rewards, values, last_value, gamma, lam)
    np.testing.assert_allclose(got, [a0, a1, a2], rtol=1e-6)
    # terminated (last value 0) with lambda = 1 gives the discounted return minus the value
    got = generalized_advantages(rewards, values, 0.0, gamma, 1.0)
    np.testing.assert_allclose(got, [1 + 0.81 * 2 - 0.5, 0.9 * 2 - 0.4, 2 - 0.3], rtol=1e-6)


def test_clipped_objective_value_loss_and_kl_by_hand():
    old = torch.zeros(1, 3)
    new = torch.log(torch.tensor([[1.5, 0.5, 1.1]]))  # ratios 1.5, 0.5, 1.1
    advantages = torch.tensor([[1.0, 1.0, -2.0]])
    values, returns = torch.tensor([[1.0, 2.0, 0.0]]), torch.tensor([[0.0, 2.0, 2.0]])
    entropy = torch.tensor([[1.0, 2.0, 3.0]])
    losses = ppo_losses(new, old, advantages, values, returns, entropy, clip=0.2)
    # min(r A, clip(r) A): 1.2 (clipped above), 0.5 (unclipped is smaller), -2.2 (1.1 * -2)
    assert losses.policy.item() == pytest.approx(-(1.2 + 0.5 - 2.2) / 3)
    assert losses.value.item() == pytest.approx(0.5 * (1 + 0 + 4) / 3)
    assert losses.entropy.item() == pytest.approx(2.0)
    assert losses.clip_fraction.item() == pytest.approx(2 / 3)
    kl = np.mean([(r - 1) - math.log(r) for r in (1.5, 0.5, 1.1)])
    assert losses.approx_kl.item() == pytest.approx(kl, rel=1e-5)
    assert losses.total(0.5, 0.01).item() == pytest.approx(
        losses.policy.item() + 0.5 * losses.value.item() - 0.01 * 2.0
    )


@pytest.fixture(scope="module")
def rl_policy(exported_root):
    cfg = rl_config(exported_root, policy=DcrlConfig(device="cpu"))
    return make_rl_policy(cfg).eval()


def rl_config(root, **changes) -> RLTrainConfig:
    """Table 2's PPO (the mechanics tested here are the paper's; the defaults add the fine-tuning recipe)."""
    env = DcrlMetaworldEnvConfig(task="reach-v3,push-v3", demo_root=str(root), episode_length=25)
    return RLTrainConfig(env=env, **{"ppo": PPOConfig(**TABLE_2), **changes})


def test_log_probs_and_entropy_match_torch_distributions(rl_policy, exported_root):
    bank = DemonstrationBank.from_dataset(DEFAULT_REPO_ID, exported_root)
    collection = bank.sample(bank.tasks[0], 2, np.random.default_rng(0), 200)
    demos, lengths = (torch.from_numpy(x)[None] for x in (collection.demos, collection.lengths))
    history = torch.from_numpy(bank.states[:6])[None]
    actions = torch.randn(1, 6, 4)
    episode = RolloutEpisode("reach-v3", collection.demos, collection.lengths, bank.states[:6], actions[0].numpy(),
                             *np.zeros((3, 6), np.float32), 0.0, False)  # fmt: skip
    sample, _ = pack_episodes([episode], [episode.rewards], [episode.rewards])
    log_prob, entropy, _ = (x.view(1, 6) for x in rl_policy.evaluate_actions(sample))
    network = rl_policy.network
    features = network(rl_policy.prepare_demos(demos, lengths), lengths, rl_policy.prepare_states(history))
    std = network.action_head.log_std.exp()
    reference = Normal(network.action_head.mean(features), std)
    torch.testing.assert_close(log_prob, reference.log_prob(actions).sum(-1))
    torch.testing.assert_close(entropy, (0.5 * torch.log(2 * math.pi * math.e * std**2)).sum().expand(1, 6))
    logits = torch.randn(2, 3, 4)
    categorical = Categorical(logits=logits)
    torch.testing.assert_close(categorical.log_prob(torch.tensor([[0, 3, 1]] * 2)),
                               torch.log_softmax(logits, -1)[:, torch.arange(3), [0, 3, 1]])  # fmt: skip


# -- envs and rollouts --------------------------------------------------------------------------------------
def test_sub_envs_cover_every_training_task():
    tasks = [f"t{i}" for i in range(7)]
    owned = [tasks_of_sub_env(tasks, i, 3) for i in range(3)]
    assert sorted(t for o in owned for t in o) == tasks
    assert [tasks_of_sub_env(tasks[:2], i, 4) for i in range(4)] == [["t0"], ["t1"], ["t0"], ["t1"]]


def test_multitask_env_draws_tasks_from_its_seed():
    factory = DcrlMetaworldEnvConfig(task="reach-v3", episode_length=10).env_factory(render_frames=False)
    env = MultiTaskEnv(["reach-v3", "push-v3"], factory)
    drawn = [env.reset(seed=s)[1]["task"] for s in range(12)]
    assert set(drawn) == {"reach-v3", "push-v3"}
    assert drawn == [env.reset(seed=s)[1]["task"] for s in range(12)]
    env.close()


@pytest.mark.slow
def test_workers_killed_while_they_build_their_envs_die_with_the_main_process(tmp_path):
    """Workers build their envs (seconds, under load more) before they first read their pipe; a main process
    killed then must not leave them running. Here building takes 5 minutes: unarmed (``lerobot_dcrl_forkserver``),
    the workers (and the forkserver, which lives while they do) outlive the kill by that long."""
    import psutil

    script = tmp_path / "main.py"
    script.write_text(
        "import os, pathlib, time\n"
        "from lerobot_dcrl.rl.envs import WorkerGroupVectorEnv\n"
        "def slow_env():\n"
        "    pathlib.Path(__file__).with_name(f'building-{os.getpid()}').touch()\n"
        "    time.sleep(300)\n"
        "if __name__ == '__main__':\n"
        "    WorkerGroupVectorEnv([slow_env, slow_env], 2)\n"
    )
    process = subprocess.Popen([sys.executable, str(script)], cwd=tmp_path)
    try:
        deadline = time.time() + 120
        while len(list(tmp_path.glob("building-*"))) < 2:  # both workers are inside their factories
            assert process.poll() is None and time.time() < deadline, "the workers never started"
            time.sleep(0.2)
        workers = psutil.Process(process.pid).children(recursive=True)
        assert {int(p.name.split("-")[1]) for p in tmp_path.glob("building-*")} <= {w.pid for w in workers}
    finally:
        process.kill()
        process.wait()
    _, alive = psutil.wait_procs(workers, timeout=10)
    assert not [p for p in alive if p.status() != psutil.STATUS_ZOMBIE], f"workers outlived the kill: {alive}"


@pytest.mark.slow
def test_a_killed_main_process_leaves_no_vizdoom_game_running(maze_root, tmp_path):
    """A maze env's VizDoom game is a process of its own, a child of the worker: a SIGKILLed worker left it
    running, orphaned (41 of them after one killed maze RL run, measured 2026-12-24). Armed with
    ``close_with_parent``, a worker whose main process is killed closes its envs, and their games end with it."""
    import psutil

    script = tmp_path / "main.py"
    script.write_text(
        "import pathlib, sys, time\n"
        "from lerobot_dcrl.envs.configs import DcrlMazeEnvConfig\n"
        "from lerobot_dcrl.rl.envs import make_training_envs\n"
        "if __name__ == '__main__':\n"
        "    cfg = DcrlMazeEnvConfig(task='MAP01,MAP51', demo_root=sys.argv[1])\n"
        "    envs = make_training_envs(['MAP01', 'MAP51'], cfg.env_factory(n_demos=None), 2, True, 2)\n"
        "    envs.reset(seed=[0, 1])\n"
        "    pathlib.Path(__file__).with_name('ready').touch()\n"
        "    time.sleep(300)\n"
    )
    process = subprocess.Popen([sys.executable, str(script), str(maze_root)], cwd=tmp_path)
    try:
        deadline = time.time() + 240
        while not (tmp_path / "ready").is_file():
            assert process.poll() is None and time.time() < deadline, "the maze envs never started"
            time.sleep(0.2)
        below = psutil.Process(process.pid).children(recursive=True)
        games = [p for p in below if p.name() == "vizdoom"]
        assert len(games) >= 2, f"no VizDoom game among the workers' processes: {below}"
    finally:
        process.kill()
        process.wait()
    _, alive = psutil.wait_procs(below, timeout=20)
    left = [p for p in alive if p.status() != psutil.STATUS_ZOMBIE]
    for p in left:  # do not leave them to the next test
        p.kill()
    assert not left, f"processes outlived the killed main process: {left}"


def test_rollout_log_probs_are_those_training_recomputes(rl_policy, exported_root):
    """Acting step by step through the cache (as evaluation does) and re-scoring whole episodes in one pass
    (as the PPO update does) must agree: otherwise the first probability ratio is not 1."""
    bank = DemonstrationBank.from_dataset(DEFAULT_REPO_ID, exported_root)
    cfg = rl_config(exported_root, policy=DcrlConfig(device="cpu"))
    tasks = ["reach-v3", "push-v3"]
    envs = make_training_envs(tasks, cfg.env.env_factory(n_demos=None), 2, use_async=False)
    description_of = {t: cfg.env.task_description(t) for t in tasks}
    episodes = collect_round(envs, rl_policy, bank, description_of, 2, [5, 6], np.random.default_rng(1))
    envs.close()
    assert all(e.length == 25 and e.last_value != 0.0 for e in episodes)  # truncated: bootstrapped
    for e in episodes:
        assert 1 <= len(e.demo_lengths) <= 2 and description_of[e.task] in bank.tasks
    sample, (old_log_probs, *_) = pack_episodes(
        episodes, [e.rewards for e in episodes], [e.rewards for e in episodes]
    )
    for layout in ("packed", "padded"):
        rl_policy.config.batch_layout = layout
        with torch.no_grad():
            log_probs, _, values = rl_policy.evaluate_actions(sample)
        torch.testing.assert_close(log_probs, old_log_probs, atol=1e-4, rtol=1e-4)
        torch.testing.assert_close(values, torch.from_numpy(np.concatenate([e.values for e in episodes])),
                                   atol=1e-4, rtol=1e-4)  # fmt: skip
    rl_policy.config.batch_layout = "packed"


def test_target_kl_stops_an_update_at_the_first_minibatch_past_it(exported_root):
    """Without target_kl an update makes all its epochs; with one, it stops at the first minibatch whose
    approximate KL from the rollout's policy exceeds 1.5 x target_kl, before stepping on it (so a tiny target
    lets only the first minibatch step), and moves the policy less."""
    from accelerate import Accelerator

    from lerobot_dcrl.rl.trainer import make_optimizer, ppo_update

    bank = DemonstrationBank.from_dataset(DEFAULT_REPO_ID, exported_root)
    cfg = rl_config(exported_root, policy=DcrlConfig(device="cpu"))
    policy = make_rl_policy(cfg).eval()
    start = {name: value.clone() for name, value in policy.state_dict().items()}
    tasks = ["reach-v3", "push-v3"]
    envs = make_training_envs(tasks, cfg.env.env_factory(n_demos=None), 4, use_async=False)
    description_of = {t: cfg.env.task_description(t) for t in tasks}
    episodes = collect_round(envs, policy, bank, description_of, 2, [1, 2, 3, 4], np.random.default_rng(0))
    envs.close()
    moved, epochs = {}, {}
    for target_kl in (None, 1e-12):
        cfg.ppo = PPOConfig(
            **{**TABLE_2, "n_epochs": 3, "batch_size": 25, "learning_rate": 1e-3, "target_kl": target_kl}
        )
        policy.load_state_dict(start)
        stats = ppo_update(cfg, policy, make_optimizer(policy, cfg), episodes, bank, np.random.default_rng(0),
                           warm_up_value=False, accelerator=Accelerator(cpu=True))  # fmt: skip
        epochs[target_kl] = stats["epochs"]
        moved[target_kl] = sum(
            (value - start[name]).abs().sum().item() for name, value in policy.state_dict().items()
        )
    assert epochs == {None: 3.0, 1e-12: 1 / 4}  # 4 episodes of 25 steps: 4 minibatches a pass
    assert 0 < moved[1e-12] < moved[None]
    with pytest.raises(ValueError, match=r"ppo\.target_kl must be > 0"):
        PPOConfig(target_kl=0.0)


def test_several_sub_envs_per_worker_give_the_same_episodes(rl_policy, exported_root):
    """Sub-env i is the same env with the same seeds however the sub-envs are spread over worker processes,
    and the policy acts for all of them in one batched call: 4 sub-envs in 2 processes, in 4, and in this one."""
    bank = DemonstrationBank.from_dataset(DEFAULT_REPO_ID, exported_root)
    cfg = rl_config(exported_root, policy=DcrlConfig(device="cpu"))
    tasks = ["reach-v3", "push-v3"]
    description_of = {t: cfg.env.task_description(t) for t in tasks}
    runs = []
    for n_workers, use_async in ((2, True), (4, True), (1, False)):
        envs = make_training_envs(tasks, cfg.env.env_factory(n_demos=None), 4, use_async, n_workers)
        torch.manual_seed(0)
        runs.append(
            collect_round(envs, rl_policy, bank, description_of, 2, [7, 8, 9, 10], np.random.default_rng(3))
        )
        envs.close()
    assert len({e.task for e in runs[0]}) == 2
    for other in runs[1:]:
        for a, b in zip(runs[0], other, strict=True):
            assert a.task == b.task and a.length == b.length and a.success == b.success
            np.testing.assert_array_equal(a.states, b.states)
            np.testing.assert_array_equal(a.actions, b.actions)
            np.testing.assert_array_equal(a.rewards, b.rewards)
    with pytest.raises(ValueError, match="n_workers must be between 1 and n_envs=4"):
        make_training_envs(tasks, cfg.env.env_factory(n_demos=None), 4, True, 5)


# -- the trainer, end to end --------------------------------------------------------------------------------
def rl_cli(exported_root, output_dir, *extra: str) -> list:
    return [
        BIN / "lerobot-dcrl-rl", "--env.type=dcrl_metaworld", "--env.task=reach-v3,push-v3",
        f"--env.demo_root={exported_root}", "--env.episode_length=30", "--env.render_frames=false",
        "--n_envs=2", "--ppo.n_steps=30", "--ppo.n_epochs=2", *TABLE_2_FLAGS, f"--output_dir={output_dir}", *extra,
    ]  # fmt: skip


@pytest.mark.slow
def test_the_rl_stage_raises_the_return(exported_root, tmp_path):
    """A result check: PPO learns. From a new dcrl policy on reach-v3 (dense reward, 30-step episodes, seeded),
    10 updates of 16 episodes each: the mean return of the last three updates is well above that of the first
    three (measured 2026-12-18: 1.2 -> 4.5; a policy that did not learn stays near its first figure)."""
    out = tmp_path / "rl"
    run_cli([BIN / "lerobot-dcrl-rl", "--env.type=dcrl_metaworld", "--env.task=reach-v3", f"--env.demo_root={exported_root}",
             "--env.episode_length=30", "--env.render_frames=false", "--policy.type=dcrl", "--policy.device=cpu",
             "--n_envs=8", "--n_workers=1", "--use_async_envs=false", "--ppo.n_steps=60", "--total_frames=4800",
             *TABLE_2_FLAGS, "--ppo.learning_rate=1e-3", "--save_freq=100", "--env_eval_freq=0", f"--output_dir={out}"])  # fmt: skip
    returns = [row.undiscounted_return for row in read_metrics(out)]
    assert len(returns) == 10
    first, last = np.mean(returns[:3]), np.mean(returns[-3:])
    assert last > first + 1.0, f"the return went from {first:.2f} to {last:.2f} over 10 updates: {returns}"


@pytest.mark.slow
def test_rl_from_a_lerobot_train_checkpoint_to_lerobot_eval(exported_root, tmp_path):
    bc = lerobot_train(DEFAULT_REPO_ID, exported_root, tmp_path / "bc")
    out = tmp_path / "rl"
    run_cli(rl_cli(exported_root, out, f"--policy.path={bc}", "--total_frames=120", "--ppo.value_warmup_updates=1",
                   "--ppo.bc_coef=0.5", "--eval_task=push-v3", "--env_eval_freq=2", "--eval.n_episodes=2",
                   "--eval.batch_size=2", "--save_freq=1"))  # fmt: skip
    rows = read_metrics(out)
    assert [r.update for r in rows] == [1, 2] and rows[-1].frames >= 120
    assert rows[0].warm_up_value and not rows[1].warm_up_value and rows[1].bc_loss is not None
    assert rows[1].eval_success is not None and rows[1].lr < rows[0].lr
    checkpoint = out / "checkpoints" / "last" / "pretrained_model"
    assert json.loads((checkpoint / "config.json").read_text())["type"] == "dcrl"
    bc_weights, rl_weights = load_file(bc / "model.safetensors"), load_file(checkpoint / "model.safetensors")
    after_value_only = load_file(out / "checkpoints" / "000001" / "pretrained_model" / "model.safetensors")
    actor = [k for k in bc_weights if k.startswith("network.") and not k.startswith("network.value_head.")]
    assert actor and all(
        torch.equal(bc_weights[k], after_value_only[k]) for k in actor
    )  # update 1: the critic's
    assert not torch.equal(
        bc_weights["network.value_head.0.weight"], after_value_only["network.value_head.0.weight"]
    )
    moved = [k for k in actor if not torch.equal(after_value_only[k], rl_weights[k])]
    assert (
        "network.action_head.mean.4.weight" in moved and len(moved) > len(actor) // 2
    )  # update 2 moved the actor
    info = lerobot_eval(checkpoint, tmp_path / "eval", "--env.type=dcrl_metaworld", "--env.task=push-v3",
                        "--env.n_demos=1", f"--env.demo_root={exported_root}", "--env.episode_length=30",
                        "--env.render_frames=false", "--env.render_size=32")  # fmt: skip
    assert info["overall"]["n_episodes"] == 2


def _optimizer_steps(checkpoint) -> float:
    return load_file(checkpoint / "training_state" / "optimizer_state.safetensors")["state/0/step"].item()


@pytest.mark.slow
def test_a_killed_run_resumes_from_its_last_checkpoint(exported_root, tmp_path):
    out = tmp_path / "rl"
    args = rl_cli(exported_root, out, "--policy.type=dcrl", "--policy.device=cpu", "--n_envs=4", "--n_workers=2",
                  "--ppo.n_steps=15", "--ppo.normalize_rewards=true", "--total_frames=6000")  # fmt: skip
    process = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 300
    while not (out / "checkpoints" / "000001").is_dir() and time.time() < deadline and process.poll() is None:
        time.sleep(0.5)
    process.send_signal(signal.SIGKILL)
    process.wait()
    done = sorted(p.name for p in (out / "checkpoints").iterdir() if p.name.isdigit())
    assert done, "the run wrote no checkpoint before the kill"
    killed_at = int(done[-1])
    steps_at_kill = _optimizer_steps(out / "checkpoints" / done[-1])
    assert steps_at_kill == 2 * killed_at  # 2 epochs x 1 minibatch per update
    frames = json.loads((out / "checkpoints" / done[-1] / "training_state" / "rl_state.json").read_text())[
        "frames"
    ]
    target = frames + 60  # one more update
    run_cli([*args[:-1], f"--total_frames={target}", "--resume=true"])
    state = json.loads((out / "checkpoints" / "last" / "training_state" / "rl_state.json").read_text())
    assert state["update"] == killed_at + 1 and state["frames"] >= target
    assert state["return_stats"]["count"] > 1  # the reward scaling's statistics continue too
    assert _optimizer_steps(out / "checkpoints" / "last") == 2 * (killed_at + 1)  # Adam's state continued
    assert [row.update for row in read_metrics(out)] == list(range(1, killed_at + 2))


# -- bad input ----------------------------------------------------------------------------------------------
def test_demonstrations_are_required(exported_root):
    """No --env.demo_root: the Hub dataset --env.demo_repo_id through LeRobot's cache; offline and not cached, a
    clear error before anything starts."""
    with pytest.raises(
        ValueError, match=r"'local/dcrl_metaworld' are not in LeRobot's cache .* HF_HUB_OFFLINE=1"
    ):
        RLTrainConfig(env=DcrlMetaworldEnvConfig(task="reach-v3"), policy=DcrlConfig())


def test_the_collection_size_is_the_policys_and_never_above_it(exported_root):
    assert rl_config(exported_root, policy=DcrlConfig(max_demos=2)).max_demos == 2
    assert (
        rl_config(exported_root, policy=DcrlConfig(max_demos=0)).max_demos == 0
    )  # no-demonstration: one flag
    with pytest.raises(ValueError, match=r"--max_demos=3 draws .* but the policy takes at most 2"):
        rl_config(exported_root, policy=DcrlConfig(max_demos=2), max_demos=3)


@pytest.mark.slow
def test_another_policy_type_is_refused(exported_root, tmp_path):
    with pytest.raises(ValueError, match=r"trains a dcrl policy.*'act'"):
        rl_config(exported_root, policy=ACTConfig())
    ACTConfig().save_pretrained(tmp_path / "act")
    result = subprocess.run(
        rl_cli(exported_root, tmp_path / "out", f"--policy.path={tmp_path / 'act'}"),
        capture_output=True,
        text=True,
    )
    assert result.returncode != 0 and "trains a dcrl policy" in result.stderr


def test_a_torn_last_metrics_line_does_not_stop_a_resume(tmp_path):
    """A kill while metrics.jsonl is being written leaves half a line; resuming drops it (and redone updates)."""
    from lerobot_dcrl.rl.checkpoint import METRICS_FILE, append_metrics

    rows = [json.dumps({"update": u, "return": 1.0}) for u in (1, 2, 3)]
    (tmp_path / METRICS_FILE).write_text("\n".join(rows) + '\n{"update": 4, "ret')
    append_metrics(tmp_path, None, keep_up_to=2)
    assert [json.loads(line)["update"] for line in (tmp_path / METRICS_FILE).read_text().splitlines()] == [
        1,
        2,
    ]
    (tmp_path / METRICS_FILE).write_text('{"upd\n' + rows[0] + "\n")
    with pytest.raises(ValueError, match="line 1 is not JSON"):
        append_metrics(tmp_path, None, keep_up_to=2)


def test_a_run_stopped_before_its_first_checkpoint_starts_again_on_resume(exported_root, tmp_path):
    """``--resume=true`` with no complete checkpoint yet (a kill before the first): with a policy given, a new run
    whose redone updates' metrics rows are dropped; with none, a clear error. (End to end: test_faults.)"""
    from lerobot_dcrl.rl.checkpoint import METRICS_FILE, checkpoints_dir, prepare_run

    out = tmp_path / "rl"
    checkpoints_dir(out).mkdir(parents=True)  # a checkpoint was being written when the run stopped
    (out / METRICS_FILE).write_text(json.dumps({"update": 1, "return": 1.0}) + "\n")
    env = DcrlMetaworldEnvConfig(task="reach-v3", demo_root=str(exported_root))
    with pytest.raises(FileNotFoundError, match=r"holds no complete checkpoint .* give the policy too"):
        prepare_run(RLTrainConfig(env=env, resume=True, output_dir=out))
    cfg = RLTrainConfig(env=env, policy=DcrlConfig(device="cpu"), resume=True, output_dir=out)
    assert prepare_run(cfg) is None and (out / METRICS_FILE).read_text() == ""


def test_an_existing_run_is_not_overwritten(exported_root, tmp_path):
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "metrics.jsonl").write_text("")
    from lerobot_dcrl.rl.checkpoint import prepare_run

    with pytest.raises(FileExistsError, match="--resume=true"):
        prepare_run(rl_config(exported_root, policy=DcrlConfig(), output_dir=tmp_path / "out"))


@pytest.mark.slow
def test_a_second_run_in_the_same_output_dir_refuses_at_once(exported_root, tmp_path):
    from lerobot_dcrl.rl.trainer import run_lock_file, train

    cfg = rl_config(exported_root, policy=DcrlConfig(device="cpu"), output_dir=tmp_path / "out", resume=False)
    busy = r"--output_dir .*out is in use by another running process"
    with lock_held_elsewhere(run_lock_file(cfg.output_dir)), pytest.raises(RuntimeError, match=busy):
        train(cfg)
    assert [p.name for p in (tmp_path / "out").iterdir()] == [".lock"]  # nothing else was written


def test_reward_scaling_leaves_the_env_rewards_in_their_units():
    """The losses see rewards divided by the running std of the discounted return (SB3's VecNormalize); the
    episodes' own rewards, which the logged returns sum, are not touched."""
    from stable_baselines3.common.running_mean_std import RunningMeanStd

    from lerobot_dcrl.rl.ppo import scale_rewards

    episodes = [np.array([-20.0, -20.0, 0.0, 100.0]), np.array([0.0, -20.0])]
    originals = [e.copy() for e in episodes]
    stats = RunningMeanStd()
    scaled = scale_rewards(episodes, stats, gamma=0.5)
    returns = np.array([-20.0, -30.0, -15.0, 92.5, 0.0, -20.0])  # G_t = 0.5 G_(t-1) + r_t per episode
    assert stats.var == pytest.approx(np.var(returns), rel=1e-3)
    for e, o, s in zip(episodes, originals, scaled, strict=True):
        np.testing.assert_array_equal(e, o)
        np.testing.assert_allclose(s, np.clip(o / np.sqrt(stats.var + 1e-8), -10, 10), rtol=1e-6)


def test_advantages_are_normalized_over_the_whole_update():
    from lerobot_dcrl.rl.ppo import normalize_advantages

    good, bad = np.array([3.0, 4.0, 5.0]), np.array([-2.0, -1.0])
    normalized = normalize_advantages([good, bad])
    steps = np.concatenate(normalized)
    assert steps.mean() == pytest.approx(0.0, abs=1e-6) and steps.std() == pytest.approx(1.0, abs=1e-5)
    assert (normalized[0] > 0).all() and (normalized[1] < 0).all()  # a bad episode stays bad


@pytest.mark.slow
def test_data_parallel_processes_share_updates(exported_root, tmp_path):
    """Two CPU processes under torchrun (gloo): each runs its own rollouts, gradients are averaged, and the
    trainer checks after every update that the replicas' weights agree (it raises otherwise)."""
    out = tmp_path / "ddp"
    run_cli([BIN / "torchrun", "--nproc_per_node=2", "-m", "lerobot_dcrl.rl.trainer", "--policy.type=dcrl",
             "--policy.device=cpu", *rl_cli(exported_root, out)[1:], "--n_envs=1", "--use_async_envs=false",
             "--total_frames=120"])  # fmt: skip
    rows = read_metrics(out)
    assert [r.update for r in rows] == [1, 2]
    assert [r.frames for r in rows] == [2 * rows[0].update_frames, 4 * rows[0].update_frames]


class _TerminatesAt(gym.Env):
    """A stand-in task that succeeds (terminates) at a set step: checks the rollout's bookkeeping when episodes
    end by termination at different steps, or all at once (no simulator needed for that)."""

    def __init__(self, task: str):
        self.end = int(task)
        self._max_episode_steps = 50
        self.observation_space = gym.spaces.Dict({"agent_pos": gym.spaces.Box(-1, 1, (39,), np.float32)})
        self.action_space = gym.spaces.Box(-1, 1, (4,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return {"agent_pos": np.zeros(39, np.float32)}, {"is_success": False}

    def step(self, action):
        self.t += 1
        done = self.t >= self.end
        return {"agent_pos": np.full(39, self.t / 50, np.float32)}, 1.0, done, False, {"is_success": done}


@pytest.mark.parametrize("ends", [["3", "7"], ["4", "4"]], ids=["one after the other", "all at once"])
def test_rounds_whose_episodes_all_terminate(rl_policy, exported_root, ends):
    """Terminated episodes leave the policy's batch, without a bootstrap step; a round in which the last
    episodes terminate together ends cleanly."""
    bank = DemonstrationBank.from_dataset(DEFAULT_REPO_ID, exported_root)
    envs = make_training_envs(ends, _TerminatesAt, 2, use_async=False)
    description = bank.tasks[0]
    episodes = collect_round(
        envs, rl_policy, bank, dict.fromkeys(ends, description), 1, [0, 1], np.random.default_rng(0)
    )
    envs.close()
    lengths = {e.task: e.length for e in episodes}
    assert lengths == {t: int(t) for t in ends} and all(e.success and e.last_value == 0.0 for e in episodes)
    assert all(e.states.shape == (e.length, 39) and e.rewards.sum() == e.length for e in episodes)


def _wandb_records(run_dir: Path) -> tuple[str, list[str], list[dict]]:
    """An offline W&B run's id, config keys and history rows, read back from its ``run-<id>.wandb`` log."""
    from wandb.proto import wandb_internal_pb2
    from wandb.sdk.internal import datastore

    (log,) = run_dir.glob("run-*.wandb")
    store = datastore.DataStore()
    store.open_for_scan(str(log))
    run_id, config, history = None, [], []
    while (data := store.scan_data()) is not None:
        record = wandb_internal_pb2.Record()
        record.ParseFromString(data)
        kind = record.WhichOneof("record_type")
        if kind == "run":
            run_id, config = record.run.run_id, [item.key for item in record.run.config.update]
        elif kind == "history":
            history.append(
                {(i.key or "/".join(i.nested_key)): json.loads(i.value_json) for i in record.history.item}
            )
    return run_id, config, history


@pytest.mark.slow
def test_tracking_logs_every_update_at_its_frame_count_and_a_resume_continues_the_run(
    exported_root, tmp_path
):
    """LeRobot's own tracker, offline: Trackio's local database on LeRobot 0.7, W&B's offline log on 0.6.1. The
    run holds each metrics row (step = frames); --resume=true continues the same run."""
    out = tmp_path / "rl"
    if TRACKER == "wandb":
        flags = ("--wandb.enable=true", "--wandb.mode=offline", "--wandb.project=dcrl-test")
        environ = {}
    else:
        flags = ("--trackio.enable=true", "--trackio.push_to_hub=false", "--trackio.project=dcrl-test",
                 "--trackio.capture_console=false")  # fmt: skip
        environ = {"TRACKIO_DIR": str(tmp_path / "trackio")}
    args = rl_cli(
        exported_root, out, "--policy.type=dcrl", "--policy.device=cpu", "--use_async_envs=false", *flags
    )
    run_cli([*args, "--total_frames=60"], env=environ)
    run_ids, history = _tracked(out, tmp_path)
    rows = read_metrics(out)
    assert len(run_ids) == 1 and [(h["step"], h["train/frames"], h["train/success"]) for h in history] == [
        (r.frames, r.frames, r.success) for r in rows
    ]
    run_cli([*args, "--total_frames=120", "--resume=true"], env=environ)
    assert _tracked(out, tmp_path)[0] == run_ids  # the same run, continued
    rows = read_metrics(out)
    steps = [h["step"] for h in _tracked(out, tmp_path)[1]]
    assert steps == [r.frames for r in rows] and steps[-1] >= 120


def _tracked(out: Path, tmp_path: Path) -> tuple[list[str], list[dict]]:
    """The tracked runs' ids and their rows (``step`` and the logged keys), read back as a user would."""
    if TRACKER == "wandb":
        runs = sorted((out / "wandb").glob("offline-run-*"))
        records = [_wandb_records(run) for run in runs]
        ids = sorted({run.name.rsplit("-", 1)[-1] for run in runs})
        return ids, [{**h, "step": h["_step"]} for _, _, rows in records for h in rows]
    code = (
        "import json; from trackio.sqlite_storage import SQLiteStorage as S; runs = S.get_runs('dcrl-test'); "
        "print(json.dumps([runs, [r for run in runs for r in S.get_logs('dcrl-test', run)]], default=str))"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                          env={**os.environ, "TRACKIO_DIR": str(tmp_path / "trackio")})  # fmt: skip
    runs, logs = json.loads(done.stdout.strip().splitlines()[-1])
    return runs, logs


def test_the_actors_learning_rate_warms_up_after_the_value_only_phase(rl_policy, exported_root):
    """Known answers: 2 value-only updates, then a 4-update warm-up: the actor's share 0, 0, 1/4, 2/4, 3/4, 1, 1;
    the optimizer's actor group (every weight but the value head's) gets it, the critic the full rate; with
    ``ppo.actor_learning_rate`` the actor's share is of its own rate."""
    from lerobot_dcrl.rl.ppo import actor_share
    from lerobot_dcrl.rl.trainer import anneal_learning_rate, make_optimizer

    assert [actor_share(u, 2, 4) for u in range(7)] == [0, 0, 0.25, 0.5, 0.75, 1, 1]
    assert [actor_share(u, 2, 0) for u in range(4)] == [0, 0, 1, 1] and actor_share(0, 0, 0) == 1
    cfg = rl_config(exported_root, policy=DcrlConfig(device="cpu"), total_frames=1000)
    cfg.ppo.learning_rate, cfg.ppo.anneal_lr, cfg.ppo.value_warmup_updates, cfg.ppo.actor_warmup_updates = (
        1e-3,
        False,
        2,
        4,
    )
    optimizer = make_optimizer(rl_policy, cfg)
    groups = {g["name"]: g for g in optimizer.param_groups}
    critic = {id(p) for p in rl_policy.network.value_head.parameters()}
    assert {id(p) for p in groups["critic"]["params"]} == critic
    assert len(groups["actor"]["params"]) + len(critic) == len(list(rl_policy.parameters()))
    anneal_learning_rate(optimizer, cfg, frames=0, update=3)
    assert groups["actor"]["lr"] == pytest.approx(0.5e-3) and groups["critic"]["lr"] == pytest.approx(1e-3)
    cfg.ppo.actor_learning_rate, cfg.ppo.anneal_lr = (
        1e-4,
        True,
    )  # the actor's own rate, annealed and warmed up
    assert anneal_learning_rate(optimizer, cfg, frames=500, update=3) == pytest.approx(0.5e-3)
    assert groups["actor"]["lr"] == pytest.approx(1e-4 * 0.5 * 0.5) and groups["critic"][
        "lr"
    ] == pytest.approx(0.5e-3)


def test_the_bc_terms_weight_decays_from_the_first_actor_update():
    from lerobot_dcrl.rl.ppo import bc_weight

    assert [bc_weight(0.5, 0.9, u, 2) for u in range(5)] == pytest.approx([0.5, 0.5, 0.5, 0.45, 0.405])
    assert bc_weight(0.5, 1.0, 100, 2) == 0.5 and bc_weight(0.0, 0.5, 3, 0) == 0.0


def test_without_value_trunk_gradients_the_value_loss_moves_the_value_head_alone(rl_policy, exported_root):
    """``--ppo.value_trunk_gradients=false``: the value loss's gradient is zero on every weight but the value
    head's; with it (the default) the shared trunk gets some."""
    bank = DemonstrationBank.from_dataset(DEFAULT_REPO_ID, exported_root)
    collection = bank.sample(bank.tasks[0], 2, np.random.default_rng(0), 200)
    episode = RolloutEpisode("reach-v3", collection.demos, collection.lengths, bank.states[:6],
                             np.random.default_rng(1).normal(size=(6, 4)).astype(np.float32),
                             *np.zeros((3, 6), np.float32), 0.0, False)  # fmt: skip
    sample, _ = pack_episodes([episode], [np.zeros(6)], [np.zeros(6)])
    head = {id(p) for p in rl_policy.network.value_head.parameters()}
    for trunk_gradients in (True, False):
        rl_policy.zero_grad()
        _, _, values = rl_policy.evaluate_actions(sample, trunk_gradients)
        (values - 1.0).pow(2).mean().backward()
        trunk = [p.grad for p in rl_policy.parameters() if id(p) not in head and p.grad is not None]
        moved = sum(float(g.abs().sum()) for g in trunk)
        assert (moved > 0) == trunk_gradients
    rl_policy.zero_grad()


FINE_TUNED_START = Path(__file__).parent.parent / "pretrained" / "dcbc_mt_metaworld_fold1_heldout_cpu"
FINE_TUNE_TASKS = ("reach-v3", "push-v3")


def fine_tune(exported_root: Path, out: Path, *recipe: str) -> tuple[list[Path], list[float]]:
    """RL from the committed fold-1 DCBC+MT checkpoint on reach-v3 and push-v3 (100-step episodes, 4 sub-envs,
    one value-only update, then two actor updates) with ``recipe``; its checkpoints after each update and its
    mean deterministic return per task (the protocol, 8 seeded episodes a task with one demonstration) of the
    start and of the last checkpoint."""
    from lerobot_dcrl.envs.benchmarks import METAWORLD
    from lerobot_dcrl.experiments.stages import EvalBudget, protocol

    run_cli([BIN / "lerobot-dcrl-rl", f"--policy.path={FINE_TUNED_START}", "--env.type=dcrl_metaworld",
             f"--env.task={','.join(FINE_TUNE_TASKS)}", f"--env.demo_root={exported_root}", "--env.episode_length=100",
             "--env.render_frames=false", "--n_envs=4", "--n_workers=1", "--use_async_envs=false", "--ppo.n_steps=100",
             "--total_frames=1600", "--save_freq=1", "--env_eval_freq=0", "--ppo.value_warmup_updates=1",
             "--ppo.learning_rate=1e-4", *recipe, f"--output_dir={out}"])  # fmt: skip
    checkpoints = sorted(p / "pretrained_model" for p in (out / "checkpoints").iterdir() if p.name != "last")
    returns = []
    for name, policy in (("start", FINE_TUNED_START), ("last", checkpoints[-1])):
        result = protocol(METAWORLD, policy, exported_root, list(FINE_TUNE_TASKS), [1], out / "eval" / name,
                          EvalBudget(episodes=8, batch_size=8), "--env.episode_length=100", in_process=True)  # fmt: skip
        returns.append(float(np.mean([t.undiscounted_return.mean for t in result.at(1).per_task.values()])))
    return checkpoints, returns


@pytest.mark.slow
def test_fine_tuning_starts_from_the_checkpoint_moves_the_actor_and_keeps_its_return(exported_root, tmp_path):
    """lerobot-dcrl-rl's defaults (the cpu recipe) from a real BC checkpoint: the value-only update leaves every
    actor weight as the checkpoint has it, the actor updates move it, and the deterministic return on the
    training tasks stays within 20% of the start's. The recipe before the fix (no warm-up of the actor, no BC
    term) fails the bound: measured 2026-12-23 on this export, start 7.90, the old recipe 3.58 (docs/rl.md)."""
    checkpoints, (start, last) = fine_tune(exported_root, tmp_path / "rl")
    assert len(checkpoints) == 3
    weights = [load_file(c / "model.safetensors") for c in (FINE_TUNED_START, *checkpoints)]
    actor = [name for name in weights[0] if not name.startswith("network.value_head.")]
    assert actor and all(torch.equal(weights[0][n], weights[1][n]) for n in actor if "log_std" not in n)
    assert any(not torch.equal(weights[1][n], weights[3][n]) for n in actor)
    assert not torch.equal(
        weights[0]["network.value_head.0.weight"], weights[1]["network.value_head.0.weight"]
    )
    assert last >= 0.8 * start, f"the deterministic training return fell from {start:.2f} to {last:.2f}"


def test_the_first_updates_comparison_reads_the_committed_measurements_as_docs_rl_gives_them(capsys):
    """``tools/rl_first_updates.py --compare`` pools each committed measurement's rollouts before and after its
    first actor step: the figures docs/rl.md quotes (the recipe 0.633 -> 0.535 over 240 and 480 episodes; the
    warm-up's first step a KL of 0.0095 on held-aside steps)."""
    from tests.cli import REPO, load_tool

    tool = load_tool("rl_first_updates")
    measured = REPO / "results" / "rl_first_updates"
    before, after = tool.before_and_after(json.loads((measured / "dcbc_mt.json").read_text()))
    assert before == (152, 240, pytest.approx(4.41, abs=0.005)) and after[:2] == (257, 480)
    tool.main([f"--compare=[{measured / 'dcbc_mt.json'},{measured / 'dcbc_mt_actor_warmup8.json'}]"])
    table = capsys.readouterr().out
    assert "| dcbc_mt | - | 0.563 | 0.633 [0.571, 0.692] (240) | 4.41 | 0.535 [0.491, 0.580] (480) |" in table
    warm_up = next(line for line in table.splitlines() if line.startswith("| dcbc_mt_actor_warmup8 |"))
    assert (
        "| actor_warmup_updates=8 | 0.00946 |" in warm_up and "initial_log_std=-1.0 target_kl=0.02" in table
    )
    with pytest.raises(SystemExit):  # a measurement that is not there: one line, exit 2
        tool.main(["--compare=[results/rl_first_updates/nothing.json]"])
