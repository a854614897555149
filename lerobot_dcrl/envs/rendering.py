"""Headless rendering set-up for MuJoCo.

MuJoCo's offscreen renderer (gymnasium's ``MujocoRenderer``) picks its GL backend from ``MUJOCO_GL`` when it
first renders, and PyOpenGL picks its platform from ``PYOPENGL_PLATFORM`` when it is first imported. Without a
display, the default (GLFW) fails; EGL needs a GPU driver; OSMesa (Debian's ``libosmesa6``, installed by
``scripts/setup.sh``) renders in software anywhere. ``configure_headless_gl`` (called when
``lerobot_dcrl.envs`` is imported, i.e. when LeRobot loads the plugin) chooses before either happens, and
``gl_available`` tells the envs whether rendering can work at all, so that without any GL they return
blank frames with one clear warning instead of crashing ``lerobot-eval``.
"""

import ctypes.util
import logging
import os
import sys

logger = logging.getLogger(__name__)


def configure_headless_gl() -> None:
    """Select OSMesa (else EGL) when there is no display and no explicit ``MUJOCO_GL``."""
    if "MUJOCO_GL" in os.environ or os.environ.get("DISPLAY"):
        return
    if "OpenGL" in sys.modules:
        logger.warning("PyOpenGL was imported before lerobot_dcrl could select a headless GL platform")
        return
    if ctypes.util.find_library("OSMesa"):
        os.environ["MUJOCO_GL"] = "osmesa"
        os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
    else:
        os.environ["MUJOCO_GL"] = "egl"
        os.environ.setdefault("PYOPENGL_PLATFORM", "egl")


def gl_available() -> bool:
    """Whether the selected backend's library exists (a cheap check; a failing context is caught later)."""
    backend = os.environ.get("MUJOCO_GL", "glfw")
    library = {"osmesa": "OSMesa", "egl": "EGL", "glfw": "glfw"}.get(backend, backend)
    return ctypes.util.find_library(library) is not None or (
        backend == "glfw" and bool(os.environ.get("DISPLAY"))
    )
