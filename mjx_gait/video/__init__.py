"""Watch a walk: render a rollout offscreen to MP4 or GIF with a camera that follows.

The command ``python -m mjx_gait.video --design PRESET|FILE --out walk.mp4`` is
``mjx_gait.cli.video``; this module is the library (``frames``, ``write_video``,
``render``).

The walk is the C MuJoCo reference simulation (``simulate_reference``: the same
MJCF, floor, ``joint_targets`` and fall rules as the MJX rollout); a frame is
rendered with ``mujoco.Renderer`` every ``50 / fps`` of its 0.02 s steps, the
tracking camera following the pelvis, a 50 mm grid drawn on the floor.  A walk
that falls ends at the last good step (held for half a second).  ``.mp4`` needs
imageio + imageio-ffmpeg (``pip install -e ".[video]"``), ``.gif`` only Pillow.

``RenderUnavailable`` (one line) is raised where nothing can render here: no
OpenGL (on a headless Linux machine ``MUJOCO_GL=egl`` is the default, see
``mjx_gait._gl``), or imageio / imageio-ffmpeg missing for MP4; the command
exits with status 3 (``EXIT_NO_RENDER``) for either.
"""

from __future__ import annotations

import math
import os
import warnings

import numpy as np

from mjx_gait import _gl

OUTPUT_DT_S = 0.02
EXIT_NO_RENDER = 3


class RenderUnavailable(RuntimeError):
    """Offscreen rendering or video encoding cannot work here (one-line message)."""


def make_renderer(model, width: int = 640, height: int = 480):
    """A ``mujoco.Renderer`` for ``model`` (its offscreen buffer grown to fit), or
    ``RenderUnavailable`` with a one-line reason.  Close it with ``.close()``."""
    import mujoco

    if _gl.GL_UNAVAILABLE:
        raise RenderUnavailable(f"no OpenGL for offscreen rendering: {_gl.GL_UNAVAILABLE}")
    if getattr(mujoco, "GLContext", None) is None:
        gl = os.environ.get(_gl.ENV, "")
        raise RenderUnavailable(
            f"no OpenGL for offscreen rendering (MUJOCO_GL={gl!r} when mujoco was imported; "
            "try MUJOCO_GL=egl)"
        )
    g = model.vis.global_
    g.offwidth, g.offheight = max(g.offwidth, width), max(g.offheight, height)
    try:
        return mujoco.Renderer(model, height=height, width=width)
    except Exception as exc:  # noqa: BLE001 - every GL failure means the same to us
        text = " ".join(str(exc).split())[:200] or type(exc).__name__
        raise RenderUnavailable(f"cannot create an OpenGL renderer: {text}") from None


def tracking_camera(model, distance=0.75, azimuth=60.0, elevation=-18.0):
    """An ``mjvCamera`` that tracks the pelvis body."""
    import mujoco

    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
    cam.trackbodyid = model.body("pelvis").id
    cam.distance, cam.azimuth, cam.elevation = distance, azimuth, elevation
    return cam


def _floor_grid(scene, center, spacing=0.05, half_lines=12, rgba=(0.2, 0.2, 0.25, 1.0)):
    """Thin boxes on the floor every ``spacing`` m around ``center`` (x, y)."""
    import mujoco

    cx = math.floor(center[0] / spacing) * spacing
    cy = math.floor(center[1] / spacing) * spacing
    half = half_lines * spacing
    eye = np.eye(3).ravel()
    for axis in (0, 1):
        for i in range(-half_lines, half_lines + 1):
            if scene.ngeom >= scene.maxgeom:
                return
            pos = np.array([cx, cy, 0.0005])
            size = np.array([half, half, 0.0003])
            pos[axis] += i * spacing
            size[axis] = 0.0008
            mujoco.mjv_initGeom(
                scene.geoms[scene.ngeom], mujoco.mjtGeom.mjGEOM_BOX, size, pos, eye,
                np.asarray(rgba, np.float32),
            )  # fmt: skip
            scene.ngeom += 1


def frames(
    design=None, *, friction: float = 0.1, restitution: float = 0.1, fps: float = 25,
    width: int = 640, height: int = 480, duration_s: float = 4.8, model=None, ctrl=None,
    camera=None,
):  # fmt: skip
    """Render the walk of ``design`` (4, 5) [deg] (or of actuator targets ``ctrl``)
    on one floor: returns (list of (height, width, 3) uint8 frames, frames per
    second actually used (50 / round(50 / fps)), the ``Outcome`` of the walk).

    Raises ``RenderUnavailable`` (one line) where no OpenGL works.
    """
    import mujoco

    from mjx_gait.model import load_model, set_floor
    from mjx_gait.reference import simulate_reference

    if not (fps > 0 and math.isfinite(fps)):
        raise ValueError(f"fps must be > 0, got {fps}")
    n_steps = int(round(duration_s / OUTPUT_DT_S))
    if n_steps < 1:
        raise ValueError(f"duration must be at least {OUTPUT_DT_S} s, got {duration_s}")
    stride = max(1, int(round(1.0 / (fps * OUTPUT_DT_S))))
    m = load_model(friction, restitution) if model is None else model
    set_floor(m, friction, restitution)
    renderer = make_renderer(m, width, height)
    cam = camera if camera is not None else tracking_camera(m)
    shown = mujoco.MjData(m)  # a copy to render: the stepping data is never touched
    out = []

    def on_step(n, m_, d):
        if n % stride:
            return
        shown.qpos[:], shown.qvel[:] = d.qpos, d.qvel
        mujoco.mj_forward(m_, shown)
        renderer.update_scene(shown, camera=cam)
        _floor_grid(renderer.scene, shown.xpos[cam.trackbodyid])
        out.append(renderer.render().copy())

    try:
        outcome = simulate_reference(
            design, friction, restitution, model=m, ctrl=ctrl, n_output_steps=n_steps,
            on_step=on_step,
        )  # fmt: skip
    finally:
        renderer.close()
    rate = 1.0 / (stride * OUTPUT_DT_S)
    if int(outcome.n_s) < n_steps and out:  # fell: hold the last good frame
        out.extend([out[-1]] * int(round(0.5 * rate)))
    return out, rate, outcome


def write_video(path: str, images, fps: float) -> str:
    """Write frames to ``path`` (.mp4 by imageio-ffmpeg, .gif by Pillow) atomically:
    a temporary file beside it, renamed when complete."""
    ext = os.path.splitext(path)[1].lower()
    if ext not in (".mp4", ".gif"):
        raise ValueError(f"{path}: the video must end in .mp4 or .gif")
    if not images:
        raise ValueError("no frames to write")
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    tmp = os.path.join(folder, f".tmp-{os.getpid()}-{os.path.basename(path)}")
    try:
        if ext == ".gif":
            from PIL import Image

            imgs = [Image.fromarray(f) for f in images]
            imgs[0].save(tmp, format="GIF", save_all=True, append_images=imgs[1:],
                         duration=int(round(1000 / fps)), loop=0)  # fmt: skip
        else:
            try:
                import imageio.v2 as imageio
                import imageio_ffmpeg  # noqa: F401
            except ImportError:
                raise RenderUnavailable(
                    'MP4 needs imageio and imageio-ffmpeg: pip install -e ".[video]" '
                    "(or write a .gif)"
                ) from None
            with warnings.catch_warnings():  # JAX warns on any fork; ffmpeg is exec'd at once
                warnings.filterwarnings("ignore", "os.fork", RuntimeWarning)
                opts = dict(fps=fps, codec="libx264", pixelformat="yuv420p", macro_block_size=2)
                with imageio.get_writer(tmp, format="FFMPEG", mode="I", **opts) as w:
                    for f in images:
                        w.append_data(f)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def render(design, path: str, **kw):
    """Render the walk of ``design`` to ``path`` (.mp4 or .gif); returns the
    ``Outcome``.  Keywords as ``frames``."""
    images, rate, outcome = frames(design, **kw)
    write_video(path, images, rate)
    return outcome
