"""Why the RL stage harms the BC policy it starts from: the first updates of the cpu scale's RL recipe, measured
step by step (issue "An RL stage that improves what it starts from"; the cause and its numbers: docs/rl.md).

    OMP_NUM_THREADS=1 .venv/bin/python tools/rl_first_updates.py \\
        --policy=pretrained/dcbc_mt_metaworld_fold1_heldout_cpu --dataset=<fold 1's training subset> \\
        --out=results/rl_first_updates/dcbc_mt

It runs the real ``lerobot-dcrl-rl`` (``trainer._train_cli``) with the flags the experiments give it at the
``cpu`` scale on fold 1's 45 training tasks (``stages.rl_flags``), and stops after ``actor_updates`` updates past
the value-only phase. ``ppo_update``'s probe records, without changing the update:

- per update: the critic's explained variance on the update's own rollout (how well the value-only phase fit),
  the scale of the raw advantages per task (their standard deviation: standardizing over the update mixes
  tasks of very different scales), and the ratio at the first minibatch (it must be 1: the rollout's
  log-probabilities and the update's agree);
- per optimizer step: the gradient norm before clipping, the share of the step each part of the network takes
  (the norm of its weights' change), the norms of the policy loss's and the value loss's gradients on the
  shared trunk (encoder and decoder), and the KL from the policy before the step and the shift of the action
  means (in units of the policy's standard deviation) on held-aside steps: episodes of the previous update,
  which this update does not train on.

Writes ``<out>.json`` (every record, the run's metrics.jsonl rows and the exact ``flags`` it ran with: the committed
measurements ran with the recipes of their day, docs/rl.md) and prints a summary. ``--rl_options`` adds flags to the RL stage (to
measure a candidate fix the same way).
"""

import dataclasses
import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from lerobot_dcrl.atomic import write_json
from lerobot_dcrl.cli_errors import one_line_errors
from lerobot_dcrl.cli_flags import parse_config
from lerobot_dcrl.demos.dataset import read_provenance
from lerobot_dcrl.envs.benchmarks import METAWORLD
from lerobot_dcrl.evaluation.protocol import success_interval
from lerobot_dcrl.experiments.scales import get_scale
from lerobot_dcrl.experiments.stages import rl_flags
from lerobot_dcrl.reporting.tables import markdown_table
from lerobot_dcrl.rl import trainer
from lerobot_dcrl.rl.checkpoint import read_metrics
from lerobot_dcrl.rl.trainer import pack_episodes

TRUNK = ("network.encoder", "network.decoder", "network.demo_embedding", "network.history_embedding")


@dataclass
class FirstUpdatesConfig:
    # The BC checkpoint the RL stage starts from (a pretrained_model directory).
    policy: Path = Path("pretrained/dcbc_mt_metaworld_fold1_heldout_cpu")
    # The training tasks' demonstration dataset (a fold's training subset; its tasks are the RL stage's).
    dataset: Path | None = None
    # The result's path without its suffix (<out>.json).
    out: Path = Path("results/rl_first_updates/dcbc_mt")
    # Where the RL run's own files (checkpoints, metrics.jsonl) go: <run_root>/<out's name>.
    run_root: Path = Path("outputs/rl_first_updates")
    # Updates past the value-only phase to measure.
    actor_updates: int = 3
    # Episodes of the previous update held aside to measure each step's KL and action-mean shift.
    held_aside_episodes: int = 8
    # Flags added to the RL stage (a candidate fix), e.g. ["--ppo.actor_warmup_updates=4"].
    rl_options: list[str] = field(default_factory=list)
    # Instead of measuring: compare these measurements (their <out>.json files): each run's rollout success
    # before its first actor step and after it, pooled, with 95% Wilson intervals (a Markdown table).
    compare: list[Path] = field(default_factory=list)

    def __post_init__(self):
        if self.compare:
            if missing := [str(p) for p in self.compare if not p.is_file()]:
                raise ValueError(f"--compare: no measurement at {', '.join(missing)}")
            return
        if self.dataset is None or not self.dataset.is_dir():
            raise ValueError(
                f"--dataset must be a dataset directory (a fold's training subset), got {self.dataset}"
            )
        if self.actor_updates < 1 or self.held_aside_episodes < 1:
            raise ValueError("--actor_updates and --held_aside_episodes must be >= 1")


class MeasuredEnoughError(Exception):
    pass


def _module(name: str) -> str:
    return ".".join(name.split(".")[:2])


def _gaussian(policy, sample):
    """The policy's action distribution on a packed sample (mean and std per step)."""
    with torch.no_grad():
        distribution = policy.network.action_head.distribution(policy.sample_features(sample))
    base = distribution.base_dist
    return base.loc.clone(), base.scale.clone()


def _kl(mean0, std0, mean1, std1) -> float:
    """Mean over steps of KL(N0 || N1), diagonal Gaussians, summed over action dimensions."""
    kl = torch.log(std1 / std0) + (std0**2 + (mean0 - mean1) ** 2) / (2 * std1**2) - 0.5
    return float(kl.sum(-1).mean())


class Probe:
    """``ppo_update``'s probe (module docstring): collects the records."""

    def __init__(self, policy_ref: dict, config: FirstUpdatesConfig, warmup_updates: int):
        self.policy_ref, self.config, self.warmup_updates = policy_ref, config, warmup_updates
        self.update, self.records, self.steps = 0, [], []
        self.held_aside, self.previous_episodes = None, None
        self.before: dict[str, torch.Tensor] = {}

    def __call__(self, event: str, **context) -> None:
        getattr(self, event)(**context)

    @property
    def policy(self):
        return self.policy_ref["policy"]

    def advantages(self, raw, normalized, returns, episodes) -> None:
        self.update += 1
        values = np.concatenate([e.values for e in episodes])
        target = np.concatenate(returns)
        by_task: dict[str, list[np.ndarray]] = {}
        for e, a in zip(episodes, raw, strict=True):
            by_task.setdefault(e.task, []).append(a)
        scales = {t: float(np.concatenate(a).std()) for t, a in by_task.items()}
        self.records.append({
            "update": self.update, "value_only": self.update <= self.warmup_updates, "episodes": len(episodes),
            "steps": int(sum(e.length for e in episodes)), "success": float(np.mean([e.success for e in episodes])),
            "explained_variance": float(1 - np.var(target - values) / max(np.var(target), 1e-12)),
            "raw_advantage_std": float(np.concatenate(raw).std()),
            "advantage_std_per_task": {"min": min(scales.values()), "median": float(np.median(list(scales.values()))),
                                       "max": max(scales.values()), "tasks": len(scales)},
            "minibatch_mean_normalized_advantage": [],
        })  # fmt: skip
        held = self.previous_episodes or episodes
        rng = np.random.default_rng(self.update)
        chosen = [
            held[i]
            for i in rng.choice(len(held), min(self.config.held_aside_episodes, len(held)), replace=False)
        ]
        self.held_aside = pack_episodes(
            chosen, [np.zeros(e.length) for e in chosen], [np.zeros(e.length) for e in chosen]
        )[0]
        self.previous_episodes = episodes
        if self.update > self.warmup_updates + self.config.actor_updates:  # its rollout measured: enough
            raise MeasuredEnoughError

    def before_step(self, minibatch, sample, old_log_probs, log_probs, advantages, returns, losses, grad_norm,
                    warm_up_value) -> None:  # fmt: skip
        record = self.records[-1]
        if minibatch == 0:
            ratio = (log_probs.detach() - old_log_probs).exp()
            record["ratio_at_first_minibatch"] = {"max_abs_deviation": float((ratio - 1).abs().max())}
        self.step = None
        if warm_up_value and minibatch > 0:  # the value head alone moves: measured once, at the first step
            return
        record["minibatch_mean_normalized_advantage"].append(float(advantages.mean()))
        self.before = {n: p.detach().clone() for n, p in self.policy.named_parameters()}
        self.step = {"update": self.update, "minibatch": minibatch, "value_only": warm_up_value,
                     "grad_norm_before_clipping": grad_norm, "policy_loss": float(losses.policy.detach()),
                     "value_loss": float(losses.value.detach()), "minibatch_steps": len(advantages),
                     "minibatch_episodes": len(sample.history_lengths)}  # fmt: skip
        if minibatch == 0:
            ratio = (log_probs.detach() - old_log_probs).exp()
            record["ratio_at_first_minibatch"] = {"max_abs_deviation": float((ratio - 1).abs().max())}
        if not warm_up_value and minibatch < 3:
            self.step["trunk_gradient_norms"] = self._trunk_gradients(
                sample, old_log_probs, advantages, returns
            )
        self.step["distribution_before"] = _gaussian(self.policy, self.held_aside)

    def _trunk_gradients(self, sample, old_log_probs, advantages, returns) -> dict[str, float]:
        """The norms of the policy loss's and the weighted value loss's gradients on the shared trunk."""
        from lerobot_dcrl.rl.ppo import ppo_losses

        saved = {n: None if p.grad is None else p.grad.clone() for n, p in self.policy.named_parameters()}
        norms = {}
        for name in ("policy", "value"):
            self.policy.zero_grad()
            log_probs, entropy, values = self.policy.evaluate_actions(sample)
            losses = ppo_losses(log_probs, old_log_probs, advantages, values, returns, entropy, 0.2)
            (losses.policy if name == "policy" else 0.5 * losses.value).backward()
            grads = [
                p.grad
                for n, p in self.policy.named_parameters()
                if n.startswith(TRUNK) and p.grad is not None
            ]
            norms[name] = float(torch.sqrt(sum((g**2).sum() for g in grads)))
        for n, p in self.policy.named_parameters():
            p.grad = saved[n]
        return norms

    def after_step(self, minibatch, warm_up_value, **_) -> None:
        if self.step is None:
            return
        moved: dict[str, float] = {}
        for n, p in self.policy.named_parameters():
            moved[_module(n)] = moved.get(_module(n), 0.0) + float(((p.detach() - self.before[n]) ** 2).sum())
        total = sum(moved.values())
        self.step["weight_change_norm"] = total**0.5
        self.step["weight_change_share"] = {k: v / total for k, v in moved.items()} if total else {}
        mean0, std0 = self.step.pop("distribution_before")
        mean1, std1 = _gaussian(self.policy, self.held_aside)
        self.step["held_aside_kl"] = _kl(mean0, std0, mean1, std1)
        self.step["held_aside_mean_shift_in_std"] = float(((mean1 - mean0).abs() / std0).mean())
        self.steps.append(self.step)


def before_and_after(measurement: dict) -> list[tuple[int, int, float]]:
    """(successes, episodes, mean return) of a measurement's rollouts before its first actor step (the value-only
    updates and the first actor update's own rollout, which precedes its step) and after it, over the updates the
    run finished (those with a metrics row)."""
    first_actor = min(r["update"] for r in measurement["updates"] if not r["value_only"])
    returns = {m["update"]: m["return"] for m in measurement["metrics"]}
    parts = []
    for before in (True, False):
        records = [
            r
            for r in measurement["updates"]
            if (r["update"] <= first_actor) == before and r["episodes"] and r["update"] in returns
        ]  # fmt: skip  (the run stops in the update after its last measured one)
        successes = sum(round(r["success"] * r["episodes"]) for r in records)
        episodes = sum(r["episodes"] for r in records)
        mean_return = sum(returns[r["update"]] * r["episodes"] for r in records) / episodes
        parts.append((successes, episodes, mean_return))
    return parts


def _ppo_settings(measurement: dict) -> dict[str, str]:
    """The RL run's ``--ppo.*`` settings, the last of a repeated flag winning (as draccus reads them)."""
    flags = [f.split("=", 1) for f in measurement["flags"] if f.startswith("--ppo.")]
    return {name.removeprefix("--ppo."): value for name, value in flags}


def comparison_table(paths: list[Path]) -> list[str]:
    """The Markdown table of ``--compare``: per measurement, the PPO settings in which it differs from the others
    (those all share are left out), the first actor step's KL on held-aside steps, and the rollout success and
    return before and after the first actor step."""
    measurements = [json.loads(p.read_text()) for p in paths]
    settings = [_ppo_settings(m) for m in measurements]
    shared = {k: v for k, v in settings[0].items() if all(s.get(k) == v for s in settings)}
    rows = []
    for path, measurement, ppo in zip(paths, measurements, settings, strict=True):
        (s0, n0, r0), (s1, n1, r1) = before_and_after(measurement)
        first_actor = min(r["update"] for r in measurement["updates"] if not r["value_only"])
        first = next((s for s in measurement["steps"] if s["update"] == first_actor), {})
        cells = [f"{s / n:.3f} [{low:.3f}, {high:.3f}] ({n})" for s, n in ((s0, n0), (s1, n1))
                 for low, high in [success_interval(s, n)]]  # fmt: skip
        differing = " ".join(f"{k}={v}" for k, v in ppo.items() if k not in shared) or "-"
        rows.append([path.stem, differing, f"{first.get('held_aside_kl', float('nan')):.3g}", cells[0], f"{r0:.2f}",
                     cells[1], f"{r1:.2f}"])  # fmt: skip
    header = ["measurement", "PPO settings not shared", "first actor step's KL (held aside)",
              "success before [95% CI] (episodes)", "return before", "success after", "return after"]  # fmt: skip
    return [f"Shared: {' '.join(f'{k}={v}' for k, v in shared.items())}", "", *markdown_table(header, rows)]


@one_line_errors("tools/rl_first_updates.py")
def main(argv: list[str] | None = None) -> None:
    config = parse_config(FirstUpdatesConfig, argv, "tools/rl_first_updates.py")
    if config.compare:
        print("\n".join(comparison_table(config.compare)))
        return
    budget = get_scale("cpu").rl
    run_dir = config.run_root / config.out.name
    if run_dir.exists():
        raise FileExistsError(
            f"{run_dir} exists (a run of this measurement); remove it or give another --out"
        )
    tasks = list(read_provenance(config.dataset)["tasks"])
    flags = rl_flags(METAWORLD, config.policy, config.dataset, tasks, run_dir, budget, *config.rl_options)
    policy_ref: dict = {}
    probe = Probe(policy_ref, config, budget.value_warmup_updates)
    real_update, real_make = trainer.ppo_update, trainer.make_rl_policy

    def make_rl_policy(*args, **kwargs):
        policy_ref["policy"] = real_make(*args, **kwargs)
        return policy_ref["policy"]

    def ppo_update(*args, **kwargs):
        return real_update(*args, **kwargs, probe=probe)

    trainer.ppo_update, trainer.make_rl_policy = ppo_update, make_rl_policy
    start = time.perf_counter()
    sys.argv = ["lerobot-dcrl-rl", *flags]
    try:
        trainer._train_cli()
    except MeasuredEnoughError:
        pass
    finally:
        trainer.ppo_update, trainer.make_rl_policy = real_update, real_make
    metrics = [row.to_json() for row in read_metrics(run_dir)]
    result = {"flags": flags, "config": {k: str(v) for k, v in dataclasses.asdict(config).items()},
              "cpu_s": round(time.perf_counter() - start, 1), "updates": probe.records, "steps": probe.steps,
              "metrics": metrics}  # fmt: skip
    config.out.parent.mkdir(parents=True, exist_ok=True)
    write_json(config.out.with_suffix(".json"), result)
    for r in probe.records:
        steps = [s for s in probe.steps if s["update"] == r["update"]]
        first = steps[0] if steps else {}
        print(f"update {r['update']} ({'value only' if r['value_only'] else 'actor'}): success {r['success']:.2f}, "
              f"EV {r['explained_variance']:.2f}, raw adv std {r['raw_advantage_std']:.3g} (per task "
              f"{r['advantage_std_per_task']['min']:.3g}..{r['advantage_std_per_task']['max']:.3g}), "
              f"ratio-1 {r.get('ratio_at_first_minibatch', {}).get('max_abs_deviation', float('nan')):.2g}, "
              f"steps {len(steps)}, first step: grad {first.get('grad_norm_before_clipping', 0):.3g}, "
              f"KL {first.get('held_aside_kl', 0):.3g}, shift {first.get('held_aside_mean_shift_in_std', 0):.3g} std, "
              f"trunk grads {first.get('trunk_gradient_norms')}")  # fmt: skip
    print(f"wrote {config.out.with_suffix('.json')}")


if __name__ == "__main__":
    main()
