"""Pick MuJoCo's OpenGL backend before anything imports ``mujoco`` (``mjx_gait.video``).

MuJoCo reads ``MUJOCO_GL`` once, when it is first imported.  On Linux this
module (imported by every module of the package that imports MuJoCo, before it):

* sets ``MUJOCO_GL=egl`` when it is unset and libEGL is installed, so offscreen
  rendering works on headless machines (Mesa's software EGL included);
* when ``MUJOCO_GL`` names a backend whose library is missing (``osmesa``
  without libOSMesa, ``egl`` without libEGL), imports MuJoCo with GL disabled
  instead: physics works, and ``video`` reports ``GL_UNAVAILABLE`` in one line
  (MuJoCo itself would fail to import).

The user's ``MUJOCO_GL`` value is left in the environment as they set it.
"""

from __future__ import annotations

import ctypes.util
import os
import sys

ENV = "MUJOCO_GL"
_LIBS = {"egl": "EGL", "osmesa": "OSMesa"}

#: why offscreen rendering cannot work in this process (None: it may)
GL_UNAVAILABLE: str | None = None


def _setup() -> None:
    global GL_UNAVAILABLE
    if not sys.platform.startswith("linux") or "mujoco" in sys.modules:
        return
    if ENV not in os.environ and ctypes.util.find_library("EGL"):
        os.environ[ENV] = "egl"
    gl = os.environ.get(ENV, "").strip().lower()
    lib = _LIBS.get(gl)
    if lib is None or ctypes.util.find_library(lib):
        return
    GL_UNAVAILABLE = f"MUJOCO_GL={gl} but lib{lib} is not installed"
    user = os.environ[ENV]
    os.environ[ENV] = "disable"
    try:
        import mujoco  # noqa: F401  (imported once, with GL disabled)
    finally:
        os.environ[ENV] = user


_setup()
