"""The AdamW of the plugin's own training loops (the RL stage, REPTILE, fine-tuning, the GPU script), in plain
PyTorch.

PyTorch's fused AdamW kernel (``fused=True``, CPU and CUDA since 2.4): one kernel over all parameters instead
of a loop over the network's 133 tensors, the same update up to float rounding. On the 2-core machine a step
of the paper's network took 79 ms with the default implementation and 6 ms fused, against ~130 ms for a PPO
minibatch's forward and backward (docs/benchmarks.md). ``lerobot-train`` builds its own AdamW (LeRobot's
``AdamWConfig``), where a step of behaviour cloning at batch 256 takes seconds and the optimizer ~1% of it.
"""

from collections.abc import Iterable

import torch


def adamw(parameters: Iterable[torch.nn.Parameter], lr: float, weight_decay: float) -> torch.optim.AdamW:
    """AdamW (Tables 2-4's optimizer) with the fused kernel where every parameter is a float32 CPU or CUDA one."""
    parameters = list(parameters)
    fused = all(p.dtype == torch.float32 and p.device.type in ("cpu", "cuda") for p in parameters)
    return torch.optim.AdamW(parameters, lr=lr, weight_decay=weight_decay, fused=fused)
