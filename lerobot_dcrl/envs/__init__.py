"""LeRobot env types of the plugin. Importing this package selects a headless GL backend for MuJoCo."""

from lerobot_dcrl.envs.rendering import configure_headless_gl

configure_headless_gl()
