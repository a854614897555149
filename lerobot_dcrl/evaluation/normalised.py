"""The expert-normalised return, the measure REGENT (Sridhar et al., 2024) and JAT (Gallouédec et al., 2024) report
across tasks: (R - R_random) / (R_expert - R_random), 0 at a uniformly random policy's return and 1 at the expert's;
and the random policy's returns it needs, rolled out in the benchmark's real env on given seeds.

    expert_normalised(value=5.0, expert=9.0, random=1.0)  # 0.5

Returns here are undiscounted (the sum of an episode's rewards, ``returns.episode_metrics``): with the paper's
modified Meta-World reward they telescope to R(s_T) - R(s_0), so they measure how far the episode got, not how fast.
"""

from collections.abc import Iterable

import numpy as np

from lerobot_dcrl.envs.benchmarks import Benchmark
from lerobot_dcrl.returns import episode_metrics


def expert_normalised(value: float, expert: float, random: float) -> float:
    """(value - random) / (expert - random): 0 at the random policy's return, 1 at the expert's (below 0 under the
    random policy's, above 1 over the expert's); an error where the two references are equal (undefined)."""
    if not np.all(np.isfinite([value, expert, random])):
        raise ValueError(
            f"the normalised return needs finite returns, got {value} (expert {expert}, random {random})"
        )
    if expert == random:
        raise ValueError(
            f"the expert's return equals the random policy's ({expert}): the normalised return is undefined"
        )
    return float((value - random) / (expert - random))


def random_policy_returns(
    bench: Benchmark, task: str, seeds: Iterable[int], max_episode_steps: int, **env_options
) -> list[float]:
    """A uniformly random policy's undiscounted return on ``task``, one episode per seed: ``bench``'s env (no
    demonstrations; ``env_options``: its other options, e.g. ``render_frames=False``) reset with the seed (the
    initial state the protocol's episode of that seed starts from), actions drawn by the action space's ``sample``
    seeded with it, until success or ``max_episode_steps``."""
    env = bench.make_env(task, max_episode_steps=max_episode_steps, **env_options)
    returns = []
    try:
        for seed in seeds:
            env.reset(seed=int(seed))
            env.action_space.seed(int(seed))
            rewards, done, success = [], False, False
            while not done:
                _, reward, terminated, truncated, info = env.step(env.action_space.sample())
                rewards.append(float(reward))
                success, done = bool(info.get("is_success", False)), terminated or truncated
            returns.append(episode_metrics(np.asarray(rewards), success)["return"])
    finally:
        env.close()
    return returns
