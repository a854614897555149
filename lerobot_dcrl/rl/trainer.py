"""``lerobot-dcrl-rl``: DCRL's reinforcement-learning stage (paper section 3, supplementary Table 2).

One demonstration-conditioned policy is trained with PPO to maximise the average return over the training
tasks, each episode given a fresh collection of demonstrations of its task. Read top to bottom:

    setup       policy (a dcrl checkpoint or from scratch), processors, demonstration bank, training envs,
                AdamW with linear learning-rate annealing, resume from the newest checkpoint
    per update  rollout rounds (``lerobot_dcrl.rl.rollout``) until n_steps * n_envs frames,
                GAE per episode, ``epochs`` passes of PPO over minibatches of whole episodes (packed: only real steps),
                optional behaviour-cloning term, value-head warm-up for the first updates,
                a log line and metrics.jsonl row, a checkpoint, every env_eval_freq updates LeRobot's eval loop
                on the held-out tasks

The run's files (checkpoints, the typed trainer state, metrics.jsonl, the lock) are ``lerobot_dcrl.rl.checkpoint``'s;
its log line and W&B, ``lerobot_dcrl.rl.run_logging``'s.

Data-parallel scale-out: under ``torchrun`` or ``accelerate launch``, every process starts from the same
weights, runs its own envs and rollouts (seeds offset by the process index) and gradients are averaged across
processes before each optimizer step (``check_replicas_agree`` verifies the weights stay equal); the main
process logs, evaluates and writes checkpoints.
"""

import contextlib
import dataclasses
import logging
import os
import time
from pathlib import Path

import numpy as np
import torch
from accelerate import Accelerator
from lerobot.configs import parser
from lerobot.utils.constants import PRETRAINED_MODEL_DIR
from stable_baselines3.common.running_mean_std import RunningMeanStd
from tqdm import tqdm

from lerobot_dcrl.atomic import exclusive
from lerobot_dcrl.cli_errors import one_line_errors
from lerobot_dcrl.demos.dataset import DemonstrationBank
from lerobot_dcrl.demos.training import TrainingBatch, check_trainable, uniform_frames
from lerobot_dcrl.envs.configs import check_demonstrations, config_tasks
from lerobot_dcrl.hub import push_pretrained_model
from lerobot_dcrl.modeling_dcrl import DcrlPolicy
from lerobot_dcrl.optimizer import adamw
from lerobot_dcrl.returns import episode_metrics, mean_metrics
from lerobot_dcrl.rl.checkpoint import (
    TrainerState,
    UpdateMetrics,
    append_metrics,
    load_checkpoint_state,
    prepare_run,
    run_lock_file,
    save_checkpoint,
)
from lerobot_dcrl.rl.configuration_rl import RLTrainConfig
from lerobot_dcrl.rl.envs import make_training_envs
from lerobot_dcrl.rl.ppo import (
    actor_share,
    bc_weight,
    generalized_advantages,
    normalize_advantages,
    ppo_losses,
    scale_rewards,
)
from lerobot_dcrl.rl.rollout import RolloutEpisode, collect_round
from lerobot_dcrl.rl.run_logging import finish_tracking, log_line, log_to_tracker, tracking_logger

TRAIN_SEED_OFFSET = 1_000_000  # training episodes never reuse lerobot-eval's seeds (cfg.seed + i)


# -- setup --------------------------------------------------------------------------------------------------
def dataset_metadata(cfg: RLTrainConfig):
    """The demonstration dataset's LeRobot metadata, read once for a new policy's features and processors'
    statistics (None when the policy comes from a checkpoint, which carries both)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata

    if cfg.policy.pretrained_path:
        return None
    return LeRobotDatasetMetadata(cfg.env.demo_repo_id, root=cfg.env.demo_root)


def make_rl_policy(cfg: RLTrainConfig, meta=None) -> DcrlPolicy:
    """The policy to train: a dcrl checkpoint (its own config and weights), or a new one whose features and
    state statistics come from the demonstration dataset (``meta``: its metadata, read if not given)."""
    from lerobot.policies.factory import make_policy

    if cfg.policy.pretrained_path:
        return make_policy(cfg.policy, env_cfg=cfg.env)
    return make_policy(cfg.policy, ds_meta=meta or dataset_metadata(cfg))


def make_processors(cfg: RLTrainConfig, meta=None):
    """LeRobot pre/post-processors saved with every checkpoint (the rollouts feed the policy raw states: it
    standardizes them itself and its processors' normalization is the identity)."""
    from lerobot.policies.factory import make_pre_post_processors

    if cfg.policy.pretrained_path:
        return make_pre_post_processors(cfg.policy, pretrained_path=str(cfg.policy.pretrained_path))
    return make_pre_post_processors(cfg.policy, dataset_stats=(meta or dataset_metadata(cfg)).stats)


def load_bank(cfg: RLTrainConfig, tasks: list[str]) -> DemonstrationBank:
    """The training tasks' demonstrations, checked against the policy's expectations."""
    check_demonstrations(tasks, cfg.env, 1)  # collections hold up to min(max_demos, available) demonstrations
    bank = DemonstrationBank.from_dataset(
        cfg.env.demo_repo_id, cfg.env.demo_root, [cfg.env.task_description(t) for t in tasks]
    )
    if cfg.ppo.bc_coef > 0:
        check_trainable(bank)
    return bank


def check_policy_fits(policy: DcrlPolicy, bank: DemonstrationBank, cfg: RLTrainConfig) -> None:
    if bank.demo_content != policy.config.demo_content and cfg.max_demos > 0:
        raise ValueError(
            f"the policy takes {policy.config.demo_content} demonstrations but {cfg.env.demo_root} holds "
            f"{bank.demo_content} ones"
        )
    if bank.state_dim != policy.state_dim:
        raise ValueError(f"the dataset's states have {bank.state_dim} dims, the policy's {policy.state_dim}")


def make_optimizer(policy: DcrlPolicy, cfg: RLTrainConfig) -> torch.optim.Optimizer:
    """AdamW over two groups: the actor (every weight but the value head's: the trunk is shared) and the critic
    (the value head), so that the actor's rate can warm up alone (``ppo.actor_warmup_updates``)."""
    critic = {id(p) for p in policy.network.value_head.parameters()}
    optimizer = adamw(policy.parameters(), lr=cfg.ppo.learning_rate, weight_decay=cfg.ppo.weight_decay)
    params = optimizer.param_groups[0].pop("params")
    group = optimizer.param_groups.pop()
    for name, members in (("actor", [p for p in params if id(p) not in critic]),
                          ("critic", [p for p in params if id(p) in critic])):  # fmt: skip
        optimizer.add_param_group({**group, "params": members, "name": name})
    return optimizer


def anneal_learning_rate(
    optimizer: torch.optim.Optimizer, cfg: RLTrainConfig, frames: int, update: int = 0
) -> float:
    """Linear annealing from ``ppo.learning_rate`` to 0 over the run's frames (derived from the frame count, so a
    resumed run continues the schedule), the actor's group from ``ppo.actor_learning_rate`` (if given) times its
    warm-up share at update ``update`` (``ppo.actor_share``); returns the critic's (the full) learning rate of the coming update."""
    remaining = max(1.0 - frames / cfg.total_frames, 0.0) if cfg.ppo.anneal_lr else 1.0
    lr = cfg.ppo.learning_rate * remaining
    actor = (
        cfg.ppo.learning_rate if cfg.ppo.actor_learning_rate is None else cfg.ppo.actor_learning_rate
    ) * remaining
    share = actor_share(update, cfg.ppo.value_warmup_updates, cfg.ppo.actor_warmup_updates)
    for group in optimizer.param_groups:
        group["lr"] = actor * share if group.get("name") == "actor" else lr
    return lr


@contextlib.contextmanager
def rollout_threads(cfg: RLTrainConfig):
    """While the env workers step, the policy's small batched inference gets the cores they leave (at least
    one thread); the PPO update, with the workers idle, gets them all back."""
    threads = torch.get_num_threads()
    workers = (cfg.n_workers or cfg.n_envs) if cfg.use_async_envs and cfg.n_envs > 1 else 0
    torch.set_num_threads(max(1, min(threads, (os.cpu_count() or 1) - workers)))
    try:
        yield
    finally:
        torch.set_num_threads(threads)


# -- one update ---------------------------------------------------------------------------------------------
def collect_update(
    cfg: RLTrainConfig,
    envs,
    policy,
    bank,
    description_of,
    rng,
    state: TrainerState,
    accelerator: Accelerator,
    timing: dict[str, float] | None = None,
) -> list[RolloutEpisode]:
    """Rollout rounds until the update's frames are reached (each round's seeds are new, on every process)."""
    episodes: list[RolloutEpisode] = []
    while sum(e.length for e in episodes) < cfg.ppo.n_steps * envs.num_envs:
        first = (state.rounds * accelerator.num_processes + accelerator.process_index) * envs.num_envs
        seeds = [cfg.seed + TRAIN_SEED_OFFSET + first + i for i in range(envs.num_envs)]
        episodes += collect_round(
            envs, policy, bank, description_of, cfg.max_demos, seeds, rng, cfg.fixed_n_demos, timing=timing
        )
        state.rounds += 1
    return episodes


def minibatch_groups(lengths: np.ndarray, n_groups: int, rng: np.random.Generator) -> list[list[int]]:
    """Episodes shuffled, then dealt to the group with the fewest steps so far (groups balanced by steps)."""
    groups: list[list[int]] = [[] for _ in range(n_groups)]
    totals = np.zeros(n_groups)
    for i in rng.permutation(len(lengths)):
        g = int(totals.argmin())
        groups[g].append(int(i))
        totals[g] += lengths[i]
    return [g for g in groups if g]


def pack_episodes(
    episodes: list[RolloutEpisode], advantages: list[np.ndarray], returns: list[np.ndarray]
) -> tuple[TrainingBatch, list[torch.Tensor]]:
    """A minibatch of whole episodes as a packed sample (collections, histories, the actions taken) and the
    flat per-step old log-probs, advantages and returns (N,), in the sample's (episode, time) order."""
    dim = episodes[0].demos.shape[-1]
    slots = max(len(e.demo_lengths) for e in episodes)
    demo_lengths = np.zeros((len(episodes), slots), np.int64)
    demo_steps = [np.zeros((0, dim), np.float32)]
    for b, e in enumerate(episodes):
        demo_lengths[b, : len(e.demo_lengths)] = e.demo_lengths
        demo_steps += [demo[:length] for demo, length in zip(e.demos, e.demo_lengths, strict=True)]
    sample = TrainingBatch(
        np.concatenate(demo_steps), demo_lengths, np.concatenate([e.states for e in episodes]),
        np.concatenate([e.actions for e in episodes]), np.array([e.length for e in episodes], np.int64),
    )  # fmt: skip
    per_step = [
        np.concatenate([e.log_probs for e in episodes]),
        np.concatenate(advantages),
        np.concatenate(returns),
    ]
    return sample, [torch.from_numpy(x.astype(np.float32)) for x in per_step]


def behaviour_cloning_term(policy: DcrlPolicy, bank: DemonstrationBank, size: int, rng) -> torch.Tensor:
    """The imitation term: BC loss of ``size`` random frames of the dataset, sampled as ``lerobot-train``
    samples them (the frame's whole episode as the history, collections of other demonstrations)."""
    sample = policy.training_sample(bank, *uniform_frames(bank, size, rng), rng)
    return policy.behaviour_cloning_loss(sample)[0].mean()


def ppo_update(
    cfg: RLTrainConfig,
    policy: DcrlPolicy,
    optimizer: torch.optim.Optimizer,
    episodes: list[RolloutEpisode],
    bank: DemonstrationBank,
    rng: np.random.Generator,
    warm_up_value: bool,
    accelerator: Accelerator,
    return_stats=None,
    probe=None,
    bc_coef: float | None = None,
) -> dict[str, float]:
    """``epochs`` passes of PPO over the update's episodes (fewer if ``ppo.target_kl`` stops them); returns the
    mean losses and diagnostics, ``epochs`` the passes made (minibatches / minibatches per pass).
    ``return_stats``: the running return statistics that scale the rewards (``ppo.normalize_rewards``).
    ``probe``: a measurement's callback (``tools/rl_first_updates.py``), called as ``probe(event, **context)`` with
    ``"advantages"`` once (the raw and normalized advantages, the returns) and ``"before_step"`` / ``"after_step"``
    around every optimizer step (the minibatch's sample and tensors, its losses, the gradient norm before
    clipping); it changes nothing of the update. ``bc_coef``: the BC term's weight this update (None: ``ppo.bc_coef``).
    """
    ppo = cfg.ppo
    bc_coef = ppo.bc_coef if bc_coef is None else bc_coef
    rewards = [e.rewards for e in episodes]
    if return_stats is not None:
        rewards = scale_rewards(rewards, return_stats, ppo.gamma)
    advantages = [
        generalized_advantages(r, e.values, e.last_value, ppo.gamma, ppo.gae_lambda)
        for r, e in zip(rewards, episodes, strict=True)
    ]
    returns = [a + e.values for a, e in zip(advantages, episodes, strict=True)]
    raw_advantages = advantages
    if ppo.normalize_advantage:
        advantages = normalize_advantages(advantages)
    if probe is not None:
        probe("advantages", raw=raw_advantages, normalized=advantages, returns=returns, episodes=episodes)
    lengths = np.array([e.length for e in episodes])
    n_groups = min(len(episodes), max(1, round(lengths.sum() / ppo.batch_size)))
    n_groups = int(accelerator.gather(torch.tensor([n_groups])).min())  # same number of steps everywhere
    value_params = {id(p) for p in policy.network.value_head.parameters()}
    stats: dict[str, list[float]] = {}
    minibatches, kl_reached = 0, False
    for _ in range(ppo.n_epochs):
        for group in minibatch_groups(lengths, n_groups, rng)[:n_groups]:
            sample, per_step = pack_episodes(
                [episodes[i] for i in group], [advantages[i] for i in group], [returns[i] for i in group]
            )
            old_log_probs, adv, ret = (t.to(accelerator.device) for t in per_step)
            log_probs, entropy, values = policy.evaluate_actions(sample, ppo.value_trunk_gradients)
            losses = ppo_losses(log_probs, old_log_probs, adv, values, ret, entropy, ppo.clip_range)
            if ppo.target_kl is not None and not warm_up_value and minibatches:  # the first always steps
                kl = losses.approx_kl.detach().reshape(1)
                if accelerator.num_processes > 1:  # every process stops at the same minibatch
                    kl = accelerator.reduce(kl, reduction="mean")
                kl_reached = kl.item() > 1.5 * ppo.target_kl
                if kl_reached:
                    break
            minibatches += 1
            if warm_up_value:
                loss = ppo.vf_coef * losses.value
            else:
                loss = losses.total(ppo.vf_coef, ppo.ent_coef)
                if bc_coef > 0:
                    bc = behaviour_cloning_term(policy, bank, ppo.bc_batch_size, rng)
                    loss = loss + bc_coef * bc
                    stats.setdefault("bc_loss", []).append(bc.item())
            optimizer.zero_grad()
            loss.backward()
            for p in policy.parameters():
                if warm_up_value and id(p) not in value_params:
                    p.grad = None  # the value head alone moves
                elif p.grad is not None and accelerator.num_processes > 1:
                    p.grad = accelerator.reduce(p.grad, reduction="mean")
            grad_norm = torch.nn.utils.clip_grad_norm_(policy.parameters(), ppo.max_grad_norm)
            if probe is not None:
                context = {"minibatch": minibatches - 1, "sample": sample, "old_log_probs": old_log_probs, "log_probs": log_probs,
                           "advantages": adv, "returns": ret, "losses": losses, "grad_norm": float(grad_norm),
                           "warm_up_value": warm_up_value}  # fmt: skip
                probe("before_step", **context)
            optimizer.step()
            if probe is not None:
                probe("after_step", **context)
            for name, value in (
                ("policy_loss", losses.policy), ("value_loss", losses.value), ("entropy", losses.entropy),
                ("approx_kl", losses.approx_kl), ("clip_fraction", losses.clip_fraction), ("grad_norm", grad_norm),
            ):  # fmt: skip
                stats.setdefault(name, []).append(float(value.detach()))
        if kl_reached:
            break
    return {
        **{name: float(np.mean(values)) for name, values in stats.items()},
        "epochs": minibatches / n_groups,
    }


def check_replicas_agree(policy: DcrlPolicy, accelerator: Accelerator) -> None:
    """Data-parallel processes must hold the same weights after every update (same start, averaged
    gradients); a cheap checksum comparison catches a divergence at once."""
    if accelerator.num_processes == 1:
        return
    checksum = torch.stack([p.detach().double().sum() for p in policy.parameters()]).sum().reshape(1)
    sums = accelerator.gather(checksum.to(accelerator.device))
    if not torch.allclose(sums, sums[0].expand_as(sums), rtol=1e-9, atol=1e-9):
        raise RuntimeError(f"data-parallel replicas diverged (weight checksums {sums.tolist()})")


def update_metrics(episodes: list[RolloutEpisode], gamma: float) -> dict[str, float]:
    """The means over an update's episodes of their figures and of their collection sizes."""
    return {
        **mean_metrics([episode_metrics(e.rewards, e.success, gamma) for e in episodes]),
        "n_demos": float(np.mean([len(e.demo_lengths) for e in episodes])),
    }


# -- evaluation on held-out tasks ---------------------------------------------------------------------------
def evaluate_held_out(cfg: RLTrainConfig, policy, preprocessor, postprocessor) -> dict:
    """LeRobot's own eval loop (``eval_policy_all``, as lerobot-train's periodic eval) on ``cfg.eval_task``."""
    from lerobot.envs.factory import make_env, make_env_pre_post_processors
    from lerobot.envs.utils import close_envs
    from lerobot.scripts.lerobot_eval import eval_policy_all

    env_cfg = dataclasses.replace(cfg.env, task=cfg.eval_task, n_demos=cfg.eval_n_demos)
    envs = make_env(env_cfg, n_envs=cfg.eval.batch_size, use_async_envs=cfg.eval.use_async_envs)
    env_preprocessor, env_postprocessor = make_env_pre_post_processors(env_cfg, cfg.policy)
    policy.eval()
    try:
        with torch.no_grad():
            info = eval_policy_all(
                envs, policy, env_preprocessor, env_postprocessor, preprocessor, postprocessor,
                cfg.eval.n_episodes, start_seed=cfg.seed,
            )  # fmt: skip
    finally:
        close_envs(envs)
        policy.train()
    overall = info["overall"]
    return {"eval_success": overall["pc_success"] / 100.0, "eval_return": overall["avg_sum_reward"]}


# -- the run ------------------------------------------------------------------------------------------------
def train(cfg: RLTrainConfig) -> Path:
    """Run (or resume) the RL stage; returns the last checkpoint. A second run in the same ``--output_dir``
    refuses at once while this one runs (the main process holds the lock; accelerate's others do not)."""
    if int(os.environ.get("RANK", "0")) != 0:
        return _train(cfg)
    with exclusive(run_lock_file(cfg.output_dir), f"--output_dir {cfg.output_dir}"):
        return _train(cfg)


def _train(cfg: RLTrainConfig) -> Path:
    resume_from = prepare_run(cfg)
    accelerator = Accelerator(cpu=cfg.policy.device == "cpu")
    torch.manual_seed(cfg.seed)  # the same initial weights in every process
    tasks = config_tasks(cfg.env)
    bank = load_bank(cfg, tasks)
    meta = dataset_metadata(cfg)
    policy = make_rl_policy(cfg, meta).to(accelerator.device).train()
    torch.manual_seed(cfg.seed + accelerator.process_index)  # then each process samples its own actions
    rng = np.random.default_rng([cfg.seed, accelerator.process_index])
    check_policy_fits(policy, bank, cfg)
    preprocessor, postprocessor = make_processors(cfg, meta)
    optimizer = make_optimizer(policy, cfg)
    state = TrainerState()
    return_stats = RunningMeanStd() if cfg.ppo.normalize_rewards else None
    if resume_from is not None:
        state = load_checkpoint_state(resume_from, optimizer)
        rng.bit_generator.state = state.rng
        if return_stats is not None and state.return_stats is not None:
            return_stats.mean, return_stats.var, return_stats.count = (
                np.float64(state.return_stats[k]) for k in ("mean", "var", "count")
            )
        append_metrics(cfg.output_dir, None, keep_up_to=state.update)
    elif cfg.ppo.initial_log_std is not None and not policy.config.discrete_actions:
        policy.network.action_head.log_std.data.fill_(cfg.ppo.initial_log_std)
    Path(cfg.output_dir).mkdir(parents=True, exist_ok=True)
    description_of = {t: cfg.env.task_description(t) for t in tasks}
    envs = make_training_envs(
        tasks, cfg.env.env_factory(n_demos=None), cfg.n_envs, cfg.use_async_envs, cfg.n_workers
    )
    bar = tqdm(total=cfg.total_frames, initial=state.frames, unit="frame", desc="dcrl rl",
               disable=not accelerator.is_main_process)  # fmt: skip
    checkpoint = resume_from
    tracker = tracking_logger(cfg, accelerator.is_main_process)
    try:
        while state.frames < cfg.total_frames:
            lr = anneal_learning_rate(optimizer, cfg, state.frames, state.update)
            start = time.perf_counter()
            policy.eval()  # no dropout while acting
            timing: dict[str, float] = {}
            with rollout_threads(cfg):
                episodes = collect_update(
                    cfg, envs, policy, bank, description_of, rng, state, accelerator, timing
                )
            policy.train()
            rollout_s = time.perf_counter() - start
            warm_up = state.update < cfg.ppo.value_warmup_updates
            bc = bc_weight(cfg.ppo.bc_coef, cfg.ppo.bc_coef_decay, state.update, cfg.ppo.value_warmup_updates)
            losses = ppo_update(
                cfg, policy, optimizer, episodes, bank, rng, warm_up, accelerator, return_stats, bc_coef=bc
            )
            check_replicas_agree(policy, accelerator)
            update_s = time.perf_counter() - start - rollout_s
            frames = sum(e.length for e in episodes)
            state.update += 1
            state.frames += int(accelerator.reduce(torch.tensor(frames), reduction="sum"))
            state.wall_s = round(state.wall_s + rollout_s + update_s, 2)
            row = {
                "update": state.update, "frames": state.frames, "update_frames": frames, **update_metrics(episodes, cfg.ppo.gamma),
                **losses, "lr": lr, "warm_up_value": warm_up, "bc_coef": bc,
                "rollout_s": round(rollout_s, 2), "update_s": round(update_s, 2),
                "inference_s": round(timing["inference_s"], 2), "env_s": round(timing["env_s"], 2),
                "fps": round(frames / (rollout_s + update_s), 1),
            }  # fmt: skip
            if accelerator.is_main_process:
                if (
                    cfg.eval_task
                    and cfg.env_eval_freq > 0
                    and (state.update % cfg.env_eval_freq == 0 or state.frames >= cfg.total_frames)
                ):
                    row.update(evaluate_held_out(cfg, policy, preprocessor, postprocessor))
                append_metrics(cfg.output_dir, UpdateMetrics.from_json(row))  # refuses a key it does not know
                if tracker is not None:
                    log_to_tracker(tracker, row)
                state.rng = rng.bit_generator.state
                if return_stats is not None:
                    state.return_stats = {
                        k: float(getattr(return_stats, k)) for k in ("mean", "var", "count")
                    }
                checkpoint = save_checkpoint(cfg, state, policy, optimizer, preprocessor, postprocessor)
                bar.update(state.frames - bar.n)
                bar.set_postfix(
                    ret=f"{row['return']:.1f}", success=f"{row['success']:.0%}", kl=f"{row['approx_kl']:.3f}"
                )
                tqdm.write(log_line(row))
            accelerator.wait_for_everyone()
    finally:
        envs.close()
        bar.close()
        finish_tracking(tracker)
    return checkpoint


@parser.wrap()
def _train_cli(cfg: RLTrainConfig) -> None:
    checkpoint = train(cfg)
    if cfg.policy is not None and cfg.policy.push_to_hub:  # the final policy, as lerobot-train pushes its own
        push_pretrained_model(checkpoint / PRETRAINED_MODEL_DIR, cfg.policy.repo_id, cfg.policy.private)


@one_line_errors("lerobot-dcrl-rl")
def main() -> None:
    from lerobot.utils.import_utils import register_third_party_plugins
    from lerobot.utils.utils import init_logging

    init_logging()
    register_third_party_plugins()
    logging.getLogger("lerobot").setLevel(logging.WARNING)
    _train_cli()


if __name__ == "__main__":
    main()
