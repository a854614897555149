"""Axial versus full attention over a collection of demonstrations: time and peak memory, forward + backward.

The paper's encoder (2 temporal + 2 cross-demonstration layers) against the same 4 encoder layers attending
over all n*T tokens at once, at n=5 demonstrations of T=500 steps, H=64, batch 8 (defaults). Each case runs
in a fresh process so that its peak resident memory above that process's baseline can be read.

    .venv/bin/python benchmarks/axial_attention.py [--n 5] [--steps 500] [--batch 8] [--repeats 3]
"""

import multiprocessing as mp
import resource
import time
from dataclasses import dataclass

import torch

from lerobot_dcrl.cli_errors import one_line_errors
from lerobot_dcrl.cli_flags import parse_config
from lerobot_dcrl.network.encoder import DemonstrationEncoder, EncoderBlock


class FullAttentionEncoder(torch.nn.Module):
    """The same number of encoder layers, each attending over all n*T tokens of a collection."""

    def __init__(self, hidden_dim: int, n_heads: int, feedforward_dim: int, n_layers: int):
        super().__init__()
        self.blocks = torch.nn.ModuleList(
            EncoderBlock(hidden_dim, n_heads, feedforward_dim, 0.0) for _ in range(n_layers)
        )

    def forward(self, x: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
        shape = x.shape
        x, valid = x.flatten(1, 2), valid.flatten(1)
        for block in self.blocks:
            x = block(x, valid)
        return x.view(shape)


def _measure(kind: str, n: int, steps: int, batch: int, repeats: int, queue) -> None:
    torch.manual_seed(0)
    torch.set_num_threads(1)
    if kind == "axial":
        model = DemonstrationEncoder(64, 8, 512, n_temporal=2, n_cross=2, dropout=0.0)
    else:
        model = FullAttentionEncoder(64, 8, 512, n_layers=4)
    x = torch.randn(batch, n, steps, 64)
    valid = torch.ones(batch, n, steps, dtype=torch.bool)
    baseline_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        model(x, valid).square().mean().backward()
        times.append(time.perf_counter() - start)
    peak_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    queue.put((min(times), (peak_kb - baseline_kb) / 1024))


def measure(kind: str, config) -> tuple[float, float]:
    context = mp.get_context("spawn")
    queue = context.Queue()
    process = context.Process(
        target=_measure, args=(kind, config.n, config.steps, config.batch, config.repeats, queue)
    )
    process.start()
    result = queue.get()
    process.join()
    return result


@dataclass
class AxialAttentionConfig:
    """``python benchmarks/axial_attention.py``: axial against full attention, time and peak memory."""

    # Demonstrations in the collection.
    n: int = 5
    # Steps of each demonstration (T).
    steps: int = 500
    # Collections in the batch.
    batch: int = 8
    # Forward + backward passes per case; the fastest is reported.
    repeats: int = 3

    def __post_init__(self):
        for flag in ("n", "steps", "batch", "repeats"):
            if getattr(self, flag) < 1:
                raise ValueError(f"--{flag} must be >= 1, got {getattr(self, flag)}")


@one_line_errors("axial_attention")
def main(argv: list[str] | None = None) -> None:
    config = parse_config(AxialAttentionConfig, argv, "benchmarks/axial_attention.py")
    print(
        f"n={config.n} demonstrations x T={config.steps} steps, H=64, batch {config.batch}, forward+backward, 1 thread"
    )
    axial_s, axial_mb = measure("axial", config)
    full_s, full_mb = measure("full", config)
    print(f"axial: {axial_s:.2f} s, peak memory +{axial_mb:.0f} MB")
    print(f"full:  {full_s:.2f} s, peak memory +{full_mb:.0f} MB")
    print(
        f"time ratio full/axial = {full_s / axial_s:.1f} (target >= 3); memory ratio full/axial = {full_mb / axial_mb:.2f}"
    )


if __name__ == "__main__":
    main()
