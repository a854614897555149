"""The paper's evaluation protocol (supplementary 3.2), run through LeRobot's eval loop.

For one policy and a set of test tasks, for each number of demonstrations n: per task, ``n_episodes`` episodes
(the paper: 300), each with a fresh collection of n demonstrations and a fresh initial state (the env draws both
at every seeded reset); per task the mean and standard deviation over those episodes of success, of the
discounted return (gamma 0.99, the paper's figure) and of the undiscounted return (``lerobot-eval``'s); over
tasks, the mean of the per-task means and the mean of the per-task standard deviations. Standard deviations are
population ones (numpy's default, ddof = 0); the paper does not say which.

Episodes run through LeRobot's ``rollout`` (the loop of ``lerobot-eval``'s ``eval_policy``: the policy's and the
env's processors, ``select_action``, LeRobot vector envs with ``FreezeAfterEpisodeEnd``), seeded as
``eval_policy`` seeds them, so success and return are the numbers a LeRobot user gets. ``rollout`` also returns
the per-step rewards, which ``lerobot-eval`` only sums: hence the discounted return.

    lerobot-dcrl-eval --policy.path=<checkpoint>/pretrained_model \
        --env.type=dcrl_metaworld --env.task=fold3 --env.demo_root=data/mw --env.render_frames=false \
        --n_demos='[1,2,3,4,5]' --eval.n_episodes=300 --eval.batch_size=4 --output_dir=outputs/protocol_fold3

Writes ``protocol.json`` in ``output_dir`` after every (n, task) pair; a killed run resumes from it. Each task's
summary keeps every episode's outcome (``outcomes``: seed, success, returns, solved at the first step), so two
conditions or policies evaluated with the same seeds compare episode by episode (paired).
"""

import dataclasses
import hashlib
import json
import logging
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from lerobot.configs import PreTrainedConfig, parser
from lerobot.envs.configs import EnvConfig
from tqdm import tqdm

import lerobot_dcrl  # noqa: F401  (registers the dcrl policy and env types with draccus)
from lerobot_dcrl import returns
from lerobot_dcrl.atomic import write_json
from lerobot_dcrl.cli_errors import one_line_errors
from lerobot_dcrl.envs.configs import config_tasks
from lerobot_dcrl.reporting.tables import markdown_table

RESULTS_FILE = "protocol.json"
METRICS = ("success", "discounted_return", "return", "solved_at_first_step")


@dataclass
class ProtocolEvalConfig:
    """``--eval.*``: the fields of ``lerobot-eval``'s ``EvalConfig`` the protocol uses, with its defaults."""

    # Episodes per task and n (the paper: 300).
    n_episodes: int = 300
    # Parallel envs per task (a gymnasium vector env).
    batch_size: int = 4
    # Step them in worker processes.
    use_async_envs: bool = False


@dataclass
class ProtocolConfig:
    """``--policy.path`` (a dcrl checkpoint), ``--env.*`` (``task``: the test tasks; ``demo_root``: the dataset
    their demonstrations come from), and the protocol's own fields."""

    # The test tasks' env: --env.type, --env.task (the test tasks), --env.demo_root (their demonstrations).
    env: EnvConfig
    # The policy: --policy.path=<checkpoint>/pretrained_model.
    policy: PreTrainedConfig | None = None
    # The numbers of demonstrations evaluated, each in turn (0: an explicit empty collection).
    n_demos: list[int] = field(default_factory=lambda: [1, 2, 3, 4, 5])
    # --eval.n_episodes, --eval.batch_size, --eval.use_async_envs, as in lerobot-eval.
    eval: ProtocolEvalConfig = field(default_factory=ProtocolEvalConfig)
    # Episode i of a task is seeded seed + i (lerobot-eval's default start seed).
    seed: int = 1000
    # Discount of the reported discounted return (the paper's 0.99).
    gamma: float = returns.DISCOUNT
    # Where protocol.json is written (after every (n, task) pair; a rerun resumes).
    output_dir: Path = Path("outputs/protocol")

    def __post_init__(self):
        policy_path = parser.get_path_arg("policy")
        if policy_path:
            cli_overrides = parser.get_cli_overrides("policy") or []
            self.policy = PreTrainedConfig.from_pretrained(policy_path, cli_overrides=cli_overrides)
            self.policy.pretrained_path = Path(policy_path)

    def validate(self) -> None:
        if self.policy is None or self.policy.pretrained_path is None:
            raise ValueError("give the policy to evaluate: --policy.path=<checkpoint>/pretrained_model")
        if self.eval.n_episodes < 1 or self.eval.batch_size < 1:
            raise ValueError(
                f"eval.n_episodes and eval.batch_size must be >= 1, got {self.eval.n_episodes}, {self.eval.batch_size}"
            )
        if not self.n_demos:
            raise ValueError("give at least one number of demonstrations: --n_demos='[1,2,3]'")

    @classmethod
    def __get_path_fields__(cls) -> list[str]:
        return ["policy"]


def protocol_config(policy: Path, flags: list[str]) -> ProtocolConfig:
    """The config ``lerobot-dcrl-eval --policy.path=<policy> <flags>`` runs, built here (for the experiments, which
    run many short evaluations in one process): ``flags`` are the command's other flags (``--env.*``, ``--n_demos``,
    ``--eval.*``, ``--output_dir``, and ``--policy.*`` overrides of the checkpoint's config such as
    ``--policy.action_selection=sample``), parsed by draccus as the command parses them."""
    import draccus

    flags = [str(flag) for flag in flags]
    overrides = parser.get_cli_overrides("policy", flags) or []
    cfg = draccus.parse(ProtocolConfig, args=[flag for flag in flags if not flag.startswith("--policy.")])
    cfg.policy = PreTrainedConfig.from_pretrained(policy, cli_overrides=overrides)
    cfg.policy.pretrained_path = Path(policy)
    return cfg


# -- statistics ---------------------------------------------------------------------------------------------
def episode_ends(done: np.ndarray) -> np.ndarray:
    """Per episode of a ``rollout`` batch (``done``: batch x steps, cumulative), the index of its last step: its
    first ``done``, or the batch's last step if it has none."""
    return np.where(done.any(axis=1), done.argmax(axis=1), done.shape[1] - 1)


def rollout_metrics(rollout_data: dict, gamma: float) -> dict[str, np.ndarray]:
    """Per episode of one LeRobot ``rollout`` batch: success, discounted and undiscounted return, and whether
    it succeeded at its first step.

    An episode's steps are those up to its first ``done`` (``done`` is cumulative); ``eval_policy`` also counts
    the step after it, where a frozen env pays no reward."""
    reward = rollout_data["reward"].double().numpy()
    done = rollout_data["done"].numpy().astype(bool)
    success = rollout_data["success"].numpy().astype(bool)
    last = episode_ends(done)
    episodes = [
        returns.episode_metrics(reward[i, : last[i] + 1], success[i, : last[i] + 1].any(), gamma)
        for i in range(len(reward))
    ]
    return {
        **{m: np.array([e[m] for e in episodes]) for m in ("success", "discounted_return", "return")},
        # the floor: episodes that succeed at their first step (a maze start within the goal radius), which
        # any policy gets (supplementary 5.1.2: starts and goals are uniform, so some are close)
        "solved_at_first_step": success[:, 0].astype(float),
    }


def success_interval(successes: int, episodes: int) -> list[float]:
    """The 95% Wilson score interval of a success rate (scipy's binomial test)."""
    from scipy.stats import binomtest

    interval = binomtest(int(successes), int(episodes)).proportion_ci(0.95, method="wilson")
    return [float(interval.low), float(interval.high)]


def task_summary(episodes: dict[str, list[float]]) -> dict[str, dict[str, float]]:
    """Metric -> mean and standard deviation over one task's episodes; success also its 95% interval; and
    ``outcomes``, every episode's seed and metrics (columns), so that conditions run on the same seeds compare
    paired."""
    summary = {m: {"mean": float(np.mean(episodes[m])), "std": float(np.std(episodes[m]))} for m in METRICS}
    n = len(episodes["success"])
    summary["success"]["ci95"] = success_interval(round(sum(episodes["success"])), n)
    summary["episodes"] = n
    summary["outcomes"] = {key: list(values) for key, values in episodes.items()}
    return summary


def across_tasks(per_task: dict[str, dict]) -> dict[str, dict[str, float]]:
    """Metric -> the mean of the per-task means and the mean of the per-task standard deviations; success
    also the 95% Wilson interval of all the tasks' episodes pooled (with equal episodes per task, the pooled
    rate is the mean of the means)."""
    result = {
        m: {
            "mean_of_means": float(np.mean([summary[m]["mean"] for summary in per_task.values()])),
            "mean_of_stds": float(np.mean([summary[m]["std"] for summary in per_task.values()])),
        }
        for m in METRICS
    }
    episodes = sum(summary["episodes"] for summary in per_task.values())
    successes = sum(round(summary["success"]["mean"] * summary["episodes"]) for summary in per_task.values())
    result["success"]["ci95"] = success_interval(successes, episodes)
    result["episodes"] = episodes
    return result


# -- the run ------------------------------------------------------------------------------------------------
def load_protocol_policy(cfg: ProtocolConfig):
    """The policy and its saved processors, as ``lerobot-eval`` builds them."""
    from lerobot.envs.factory import make_env_pre_post_processors
    from lerobot.policies.factory import make_policy, make_pre_post_processors

    policy = make_policy(cfg.policy, env_cfg=cfg.env).eval()
    processors = make_pre_post_processors(cfg.policy, pretrained_path=str(cfg.policy.pretrained_path))
    return policy, processors, make_env_pre_post_processors(cfg.env, cfg.policy)


def evaluate_task(
    cfg: ProtocolConfig, env, policy, processors, env_processors, bar: tqdm | None = None
) -> dict[str, list[float]]:
    """``cfg.eval.n_episodes`` episodes of one task's vector env, in batches of its size, seeded as ``eval_policy``
    (``bar``: counts the episodes)."""
    from lerobot.scripts.lerobot_eval import rollout

    episodes: dict[str, list[float]] = {"seed": [], **{m: [] for m in METRICS}}
    for first in range(0, cfg.eval.n_episodes, env.num_envs):
        seeds = list(range(cfg.seed + first, cfg.seed + first + env.num_envs))
        with torch.no_grad():
            data = rollout(env, policy, *env_processors, *processors, seeds=seeds)
        episodes["seed"] += seeds
        for metric, values in rollout_metrics(data, cfg.gamma).items():
            episodes[metric] += values.tolist()
        if bar is not None:
            bar.update(min(env.num_envs, cfg.eval.n_episodes - first))
    return {m: values[: cfg.eval.n_episodes] for m, values in episodes.items()}


def check_every_n(cfg: ProtocolConfig, names: list[str]) -> None:
    """Every task (and the task its demonstrations come from) has at least max(n_demos) demonstrations in the
    dataset: one error before anything runs."""
    from lerobot_dcrl.envs.configs import check_demonstrations, demo_task_of

    largest = max(cfg.n_demos, default=0)
    if largest and cfg.env.demo_root:
        demo_tasks = demo_task_of(cfg.env)
        check_demonstrations(list(dict.fromkeys(demo_tasks[t] for t in names)), cfg.env, largest)


# a protocol.json's settings: the sha256 of the evaluated checkpoint's weights
POLICY_FINGERPRINT = "policy_sha256"


def policy_fingerprint(policy_path: str | Path) -> str | None:
    """The sha256 of a local checkpoint's weights (its ``model.safetensors``); None for a Hub id or a directory
    without them (nothing to compare)."""
    weights = Path(policy_path) / "model.safetensors"
    return hashlib.sha256(weights.read_bytes()).hexdigest() if weights.is_file() else None


def require_same_policy(stored: Mapping, fingerprint: str | None, where: Path) -> None:
    """Refuse to resume or reuse the results ``stored`` (a protocol.json at ``where``) for another checkpoint than
    the one they were measured with: a stage trained again into the same directory (``checkpoints/last``) has the
    same path and other weights. Results written before fingerprints were recorded are accepted."""
    before = stored.get("settings", {}).get(POLICY_FINGERPRINT)
    if before and fingerprint and before != fingerprint:
        raise ValueError(
            f"{where} holds results of another checkpoint (weights sha256 {before[:12]}..., this one's "
            f"{fingerprint[:12]}...): give another --output_dir, or move that one aside"
        )


def run_protocol(cfg: ProtocolConfig) -> dict:
    """All (n, task) pairs not yet in ``output_dir/protocol.json``; returns the completed results."""
    from lerobot.envs.factory import make_env
    from lerobot.envs.utils import close_envs

    cfg.validate()
    output = Path(cfg.output_dir) / RESULTS_FILE
    results = json.loads(output.read_text()) if output.is_file() else {"per_n": {}}
    fingerprint = policy_fingerprint(cfg.policy.pretrained_path)
    require_same_policy(results, fingerprint, output)  # a resumed evaluation: the same checkpoint's episodes
    results["settings"] = {
        "policy": str(cfg.policy.pretrained_path), "env": cfg.env.type, "task": cfg.env.task,
        "n_episodes": cfg.eval.n_episodes, "seed": cfg.seed, "gamma": cfg.gamma, POLICY_FINGERPRINT: fingerprint,
    }  # fmt: skip
    names = config_tasks(cfg.env)
    check_every_n(cfg, names)  # before the first episode: not after finishing the smaller n
    policy, processors, env_processors = load_protocol_policy(cfg)
    pairs = tqdm(total=len(cfg.n_demos) * len(names), desc="(n, task) pairs", unit="pair")
    episodes_bar = tqdm(total=len(cfg.n_demos) * len(names) * cfg.eval.n_episodes, desc="episodes", unit="ep")
    for n in cfg.n_demos:
        done = results["per_n"].setdefault(str(n), {"per_task": {}})
        finished = [task for task in names if task in done["per_task"]]
        pairs.update(len(finished))
        episodes_bar.update(len(finished) * cfg.eval.n_episodes)
        if len(finished) == len(names):
            continue
        env_cfg = dataclasses.replace(cfg.env, n_demos=n)
        envs = make_env(env_cfg, n_envs=cfg.eval.batch_size, use_async_envs=cfg.eval.use_async_envs)
        try:
            for group, tasks in env_cfg.task_groups().items():
                for task_id, task in enumerate(tasks):
                    env = envs[group][task_id]
                    if task in done["per_task"]:
                        continue
                    pairs.set_postfix_str(f"n={n} {task}")
                    episodes = evaluate_task(cfg, env, policy, processors, env_processors, episodes_bar)
                    # LeRobot's make_env builds every task's envs up front; each holds its simulator (a VizDoom
                    # game process per sub-env) until closed: close it now, not when the last task is done
                    env.close()
                    done["per_task"][task] = task_summary(episodes)
                    done["across_tasks"] = across_tasks(done["per_task"])
                    write_json(output, results)
                    pairs.update(1)
        finally:
            close_envs(envs)
    pairs.close()
    episodes_bar.close()
    return results


def protocol_table(results: dict) -> str:
    """Markdown: per n, the mean of means (mean of standard deviations) of each metric over tasks, the 95%
    interval of success, and the episodes."""
    rows = []
    for n, per_n in sorted(results["per_n"].items(), key=lambda item: int(item[0])):
        across = per_n["across_tasks"]
        cells = [f"{across[m]['mean_of_means']:.3f} ({across[m]['mean_of_stds']:.3f})" for m in METRICS]
        low, high = across["success"]["ci95"]
        rows.append([n, *cells, f"[{low:.3f}, {high:.3f}]", len(per_n["per_task"]), across["episodes"]])
    return "\n".join(markdown_table(["n", *METRICS, "success 95% CI", "tasks", "episodes"], rows))


@parser.wrap()
def protocol_main(cfg: ProtocolConfig) -> None:
    logging.info("evaluating %s on %s", cfg.policy.pretrained_path, cfg.env.task)
    print(protocol_table(run_protocol(cfg)))


@one_line_errors("lerobot-dcrl-eval")
def main() -> None:
    protocol_main()


if __name__ == "__main__":
    main()
