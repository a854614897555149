"""The optional extras of ``lerobot_policy_dcrl`` (``pyproject.toml``) and the one error a missing one gives.

``pip install lerobot_policy_dcrl`` is the Meta-World benchmark, the ``dcrl`` policy, its RL stage and the
evaluation protocol; ``[maze]`` adds the navigation benchmark, ``[report]`` the experiments' figures;
``[all]`` is both (what ``scripts/setup.sh`` installs).
"""

import importlib
from types import ModuleType

# module imported -> (distribution to install, the extra that holds it)
EXTRAS = {
    "vizdoom": ("vizdoom", "maze"),
    "omg": ("omgifol", "maze"),
    "matplotlib": ("matplotlib", "report"),
    "sklearn": ("scikit-learn", "report"),
}


def require(module: str, purpose: str) -> ModuleType:
    """Import ``module`` of an optional extra; when its distribution is missing, an ``ImportError`` naming
    the extra to install (any other import failure is raised as it is)."""
    top = module.split(".")[0]
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as error:
        if error.name != top or top not in EXTRAS:
            raise
        distribution, extra = EXTRAS[top]
        raise ImportError(
            f"{purpose} needs {distribution}, which is not installed: pip install 'lerobot_policy_dcrl[{extra}]'"
        ) from error


def pyplot() -> ModuleType:
    """``matplotlib.pyplot`` drawing to files (the Agg backend), from the ``report`` extra."""
    require("matplotlib", "drawing the figures (PNG)").use("Agg")
    return require("matplotlib.pyplot", "drawing the figures (PNG)")
