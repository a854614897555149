"""DCRL (Demonstration-Conditioned Reinforcement Learning, Dance et al., ICML 2021) for LeRobot.

Importing this package registers the plugin's LeRobot types: the ``dcrl_metaworld`` env type.
"""

from lerobot_dcrl.envs.configs import DcrlMetaworldEnvConfig

__all__ = ["DcrlMetaworldEnvConfig"]
