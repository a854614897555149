"""Entry module found by LeRobot's plugin discovery (distributions named ``lerobot_policy_*``).

Importing it imports :mod:`lerobot_dcrl`, which registers the ``dcrl_metaworld`` env type.
"""

import lerobot_dcrl  # noqa: F401
