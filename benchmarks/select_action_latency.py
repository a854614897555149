"""select_action latency over a 500-step episode: with the demonstration and history caches vs re-encoding.

n=5 demonstrations of 500 steps (Table 1 network, batch 1, one thread). Cached: the policy's select_action,
which encodes the demonstrations once per episode and extends the history decoder's key/value cache by one
step. Re-encoding: what a policy without caches does at every step, encoding the demonstrations and decoding
the whole history so far (timed at every --stride-th step, which samples every history length evenly).

    .venv/bin/python benchmarks/select_action_latency.py [--steps 500] [--demo_steps 500] [--stride 25]
"""

import statistics
import time
from dataclasses import dataclass

import torch
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.policies.factory import make_policy_config

from lerobot_dcrl.cli_errors import one_line_errors
from lerobot_dcrl.cli_flags import parse_config
from lerobot_dcrl.modeling_dcrl import DcrlPolicy


@dataclass
class SelectActionLatencyConfig:
    """``python benchmarks/select_action_latency.py``: select_action with caches against re-encoding."""

    # Steps of the episode (the history grows to this length).
    steps: int = 500
    # Steps of each demonstration.
    demo_steps: int = 500
    # Demonstrations in the collection.
    n: int = 5
    # Re-encoding is timed at every --stride-th step (which samples every history length evenly).
    stride: int = 25

    def __post_init__(self):
        for flag in ("steps", "demo_steps", "n", "stride"):
            if getattr(self, flag) < 1:
                raise ValueError(f"--{flag} must be >= 1, got {getattr(self, flag)}")


@one_line_errors("select_action_latency")
def main(argv: list[str] | None = None) -> None:
    config = parse_config(SelectActionLatencyConfig, argv, "benchmarks/select_action_latency.py")
    torch.set_num_threads(1)
    torch.manual_seed(0)
    policy_config = make_policy_config(
        "dcrl",
        device="cpu",
        input_features={"observation.state": PolicyFeature(type=FeatureType.STATE, shape=(39,))},
        output_features={"action": PolicyFeature(type=FeatureType.ACTION, shape=(4,))},
    )
    policy = DcrlPolicy(policy_config).eval()
    demos = torch.randn(1, config.n, config.demo_steps, 43)
    lengths = torch.full((1, config.n), config.demo_steps)
    states = torch.randn(config.steps, 1, 39)

    cached = []
    policy.reset()
    with torch.inference_mode():
        for t in range(config.steps):
            start = time.perf_counter()
            policy.select_action(
                {
                    "observation.state": states[t],
                    "observation.demos": demos,
                    "observation.demo_lengths": lengths,
                }
            )
            cached.append(time.perf_counter() - start)

        recomputed = []
        prepared_demos = policy.prepare_demos(demos, lengths)
        for t in range(0, config.steps, config.stride):
            start = time.perf_counter()
            features = policy.network(
                prepared_demos, lengths, policy.prepare_states(states[: t + 1].transpose(0, 1))
            )
            policy.network.action_head.mode(features[:, -1])
            recomputed.append(time.perf_counter() - start)

    cached_ms, recomputed_ms = 1000 * statistics.median(cached), 1000 * statistics.median(recomputed)
    print(
        f"episode of {config.steps} steps, n={config.n} demonstrations of {config.demo_steps} steps, batch 1, 1 thread"
    )
    print(
        f"cached select_action: median {cached_ms:.2f} ms/step (first step, which encodes: {1000 * cached[0]:.1f} ms)"
    )
    print(f"re-encoding every step: median {recomputed_ms:.1f} ms/step")
    print(f"speed-up = {recomputed_ms / cached_ms:.0f}x (target >= 10x; cached target <= 2 ms)")


if __name__ == "__main__":
    main()
