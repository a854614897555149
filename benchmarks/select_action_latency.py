"""select_action latency over a 500-step episode: with the demonstration and history caches vs re-encoding.

n=5 demonstrations of 500 steps (Table 1 network, batch 1, one thread). Cached: the policy's select_action,
which encodes the demonstrations once per episode and extends the history decoder's key/value cache by one
step. Re-encoding: what a policy without caches does at every step, encoding the demonstrations and decoding
the whole history so far (timed at every --stride-th step, which samples every history length evenly).

    .venv/bin/python benchmarks/select_action_latency.py [--steps 500] [--demo_steps 500] [--stride 25]
"""

import argparse
import statistics
import time

import torch
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.policies.factory import make_policy_config

from lerobot_dcrl.modeling_dcrl import DcrlPolicy


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=500)
    parser.add_argument("--demo_steps", type=int, default=500)
    parser.add_argument("--n", type=int, default=5)
    parser.add_argument("--stride", type=int, default=25)
    args = parser.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    config = make_policy_config(
        "dcrl",
        device="cpu",
        input_features={"observation.state": PolicyFeature(type=FeatureType.STATE, shape=(39,))},
        output_features={"action": PolicyFeature(type=FeatureType.ACTION, shape=(4,))},
    )
    policy = DcrlPolicy(config).eval()
    demos = torch.randn(1, args.n, args.demo_steps, 43)
    lengths = torch.full((1, args.n), args.demo_steps)
    states = torch.randn(args.steps, 1, 39)

    cached = []
    policy.reset()
    with torch.inference_mode():
        for t in range(args.steps):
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
        for t in range(0, args.steps, args.stride):
            start = time.perf_counter()
            features = policy.network(
                prepared_demos, lengths, policy.prepare_states(states[: t + 1].transpose(0, 1))
            )
            policy.network.action_head.mode(features[:, -1])
            recomputed.append(time.perf_counter() - start)

    cached_ms, recomputed_ms = 1000 * statistics.median(cached), 1000 * statistics.median(recomputed)
    print(
        f"episode of {args.steps} steps, n={args.n} demonstrations of {args.demo_steps} steps, batch 1, 1 thread"
    )
    print(
        f"cached select_action: median {cached_ms:.2f} ms/step (first step, which encodes: {1000 * cached[0]:.1f} ms)"
    )
    print(f"re-encoding every step: median {recomputed_ms:.1f} ms/step")
    print(f"speed-up = {recomputed_ms / cached_ms:.0f}x (target >= 10x; cached target <= 2 ms)")


if __name__ == "__main__":
    main()
