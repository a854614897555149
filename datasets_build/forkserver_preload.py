"""First module of a forkserver's preload list: the forkserver then dies with the process that started it.

A forkserver imports its preload list before it serves anything, which for the exporter (LeRobot, Meta-World,
VizDoom) takes seconds; killed during that time, its parent would otherwise leave it importing on. Importing
this module anywhere else has the same effect on that process, so only a forkserver's preload names it.
"""

from datasets_build.processes import die_with_parent

die_with_parent()
