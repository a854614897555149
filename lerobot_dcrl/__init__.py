"""DCRL (Demonstration-Conditioned Reinforcement Learning, Dance et al., ICML 2021) for LeRobot.

Importing this package registers the plugin's LeRobot types: the ``dcrl`` policy and the ``dcrl_metaworld`` and
``dcrl_maze`` env types; and, for users outside LeRobot, the gymnasium ids ``dcrl/MetaWorld-v0`` and
``dcrl/Maze-v0`` (``gym.make("dcrl/Maze-v0", task="MAP51", n_demos=3, demo_root=...)``).
"""

from lerobot_dcrl.configuration_dcrl import DcrlConfig
from lerobot_dcrl.envs.benchmarks import BENCHMARKS
from lerobot_dcrl.envs.configs import DcrlMazeEnvConfig, DcrlMetaworldEnvConfig
from lerobot_dcrl.envs.demonstrations import register_gym_envs
from lerobot_dcrl.envs.integration import register_sim_integrations
from lerobot_dcrl.modeling_dcrl import DcrlPolicy
from lerobot_dcrl.processor_dcrl import make_dcrl_pre_post_processors

register_gym_envs()
register_sim_integrations([b.env_type for b in BENCHMARKS.values()])

__all__ = [
    "DcrlConfig",
    "DcrlMazeEnvConfig",
    "DcrlMetaworldEnvConfig",
    "DcrlPolicy",
    "make_dcrl_pre_post_processors",
]
