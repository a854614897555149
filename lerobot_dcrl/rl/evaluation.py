"""Per-task success, return and discounted return of a dcrl policy, from the RL stage's own rollout rounds.

LeRobot's eval loop (``lerobot-eval``, and the RL trainer's periodic evaluation) reports success and the
undiscounted return. With the paper's modified Meta-World reward the undiscounted return telescopes to
R(s_T) - R(s_0) and barely depends on how fast a task is done; the paper compares discounted returns
(gamma = 0.99), which is what PPO maximises. This evaluation acts deterministically (the policy's mode)
through ``collect_round``, the path whose step-by-step actions are tested to equal ``select_action``'s, on
seeded episodes of one task at a time, with collections of exactly ``n_demos`` demonstrations.
"""

import numpy as np

from lerobot_dcrl.demos.dataset import DemonstrationBank
from lerobot_dcrl.modeling_dcrl import DcrlPolicy
from lerobot_dcrl.rl.envs import make_training_envs
from lerobot_dcrl.rl.rollout import collect_round

EVAL_SEED = 2_000_000  # apart from training (1_000_000+) and lerobot-eval (1000+) seeds


def discounted_return(rewards: np.ndarray, gamma: float) -> float:
    return float(np.sum(rewards * gamma ** np.arange(len(rewards))))


def evaluate_tasks(
    policy: DcrlPolicy,
    env_cfg,
    bank: DemonstrationBank,
    tasks: list[str],
    n_episodes: int,
    n_demos: int,
    n_envs: int = 2,
    gamma: float = 0.99,
    seed: int = EVAL_SEED,
) -> dict[str, dict[str, float]]:
    """Task -> {success, return, discounted_return, episode_length}, over ``n_episodes`` episodes each (the same
    seeds for every policy evaluated)."""
    policy.eval()
    results = {}
    rng = np.random.default_rng(seed)
    for task in tasks:
        envs = make_training_envs([task], env_cfg.env_factory(n_demos=None), n_envs)
        description_of = {task: env_cfg.task_description(task)}
        episodes = []
        for first in range(0, n_episodes, n_envs):
            seeds = [seed + first + i for i in range(n_envs)]
            episodes += collect_round(envs, policy, bank, description_of, n_demos, seeds, rng, True, True)
        envs.close()
        episodes = episodes[:n_episodes]
        results[task] = {
            "success": float(np.mean([e.success for e in episodes])),
            "return": float(np.mean([e.rewards.sum() for e in episodes])),
            "discounted_return": float(np.mean([discounted_return(e.rewards, gamma) for e in episodes])),
            "episode_length": float(np.mean([e.length for e in episodes])),
        }
    return results
