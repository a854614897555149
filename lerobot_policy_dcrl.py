"""Entry module found by LeRobot's plugin discovery (distributions named ``lerobot_policy_*``).

Importing it imports :mod:`lerobot_dcrl`, which registers the ``dcrl`` policy and the env types. LeRobot's
commands (``lerobot-train``, ``lerobot-eval``, ...) import it before they parse their arguments; for them it
also installs ``lerobot_dcrl.cli_errors.install_excepthook``, so bad input to a ``dcrl`` config or policy is
one line and exit code 2 there too.
"""

import sys
from pathlib import Path

import lerobot_dcrl  # noqa: F401

if sys.argv and Path(sys.argv[0]).name.startswith("lerobot-"):
    from lerobot_dcrl.cli_errors import install_excepthook

    install_excepthook()
