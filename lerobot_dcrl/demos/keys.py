"""What a demonstration collection is called in an observation, and how large one may be (env, policy, RL).

An env returns a collection as ``demos`` (n, T, d) and ``demo_lengths`` (n,); LeRobot's observation
preprocessing prefixes both with ``observation.``, which is how the policy reads them.
"""

from lerobot.utils.constants import OBS_PREFIX

MAX_DEMOS = 5  # the paper's collections hold 1 to 5 demonstrations
DEMOS = "demos"  # the env's observation key of the demonstrations
DEMO_LENGTHS = "demo_lengths"  # the env's observation key of their lengths
OBS_DEMOS = OBS_PREFIX + DEMOS  # the policy's
OBS_DEMO_LENGTHS = OBS_PREFIX + DEMO_LENGTHS
