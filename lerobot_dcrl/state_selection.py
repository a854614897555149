"""Which dims of ``observation.state`` a ``dcrl`` policy reads: data the benchmark registry gives the policy.

The paper selects 13 of Meta-World's 39 observation dims (supplementary 4.1.2). That rule is a fact about the
benchmark, and its home is the benchmark registry (``lerobot_dcrl.envs.metaworld_tasks``), which registers it
here by state size when the package is imported. The policy config reads the registered selection for its
dataset's state size (``DcrlConfig.resolve_state_indices``) and stores it as its own ``state_indices``, so the
policy knows no benchmark and a saved checkpoint carries the dims it reads.
"""

_SELECTIONS: dict[int, tuple[int, ...]] = {}


def register_state_selection(state_dim: int, indices: tuple[int, ...]) -> None:
    """The paper's selection for states of ``state_dim`` dims (one per size)."""
    if not all(0 <= i < state_dim for i in indices):
        raise ValueError(
            f"a selection of {state_dim}-dim states must index 0..{state_dim - 1}, got {indices}"
        )
    _SELECTIONS[state_dim] = tuple(indices)


def registered_state_selection(state_dim: int) -> tuple[int, ...] | None:
    """The registered selection for ``state_dim``-dim states (None: none registered: the policy reads all)."""
    return _SELECTIONS.get(state_dim)


def registered_state_sizes() -> list[int]:
    return sorted(_SELECTIONS)
