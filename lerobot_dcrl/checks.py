"""Input checks every config shares (one home: the configs' ``__post_init__`` call them).

A NaN or infinite number in a setting (``--ppo.learning_rate=nan``, ``--policy.optimizer_lr=inf``) never
makes sense here and otherwise ends far from its cause, in a NaN loss or a library's traceback; it is refused
where the config is built, naming the flag.
"""

import contextlib
import dataclasses
import math
from collections.abc import Iterator


def require_finite_numbers(config, prefix: str = "") -> None:
    """Raise ``ValueError`` naming the first float field of ``config`` (a dataclass; nested ones and tuples or
    lists of floats included) that is NaN or infinite. ``prefix``: how the command line spells the config's
    fields (``"ppo."`` gives ``--ppo.learning_rate``)."""
    for field in dataclasses.fields(config):
        value = getattr(config, field.name, None)
        flag = f"{prefix}{field.name}"
        values = value if isinstance(value, tuple | list) else [value]
        for item in values:
            if isinstance(item, float) and not math.isfinite(item):
                raise ValueError(f"--{flag} must be a finite number, got {item}")
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            require_finite_numbers(value, f"{flag}.")


@contextlib.contextmanager
def readable_weights(path) -> Iterator[None]:
    """Reading ``path`` (a ``.safetensors`` file) in the block: a damaged or incomplete file (a copy or a
    download that stopped) raises ``ValueError`` naming it, instead of the reader's own error."""
    from safetensors import SafetensorError

    try:
        yield
    except SafetensorError as error:
        raise ValueError(
            f"cannot read the weights {path} ({error}): the file is damaged or incomplete; copy, download or "
            "save it again"
        ) from None
