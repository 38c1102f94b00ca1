"""Watch a walk: render a rollout offscreen to MP4 or GIF with a camera that follows.

    python -m mjx_gait.video --design PRESET|FILE --out walk.mp4
                             [--friction 0.1] [--restitution 0.1] [--fps 25]
                             [--width 640] [--height 480] [--duration 4.8]

The walk is the C MuJoCo reference simulation (``simulate_reference``: the same
MJCF, floor, ``joint_targets`` and fall rules as the MJX rollout); a frame is
rendered with ``mujoco.Renderer`` every ``50 / fps`` of its 0.02 s steps, the
tracking camera following the pelvis, a 50 mm grid drawn on the floor.  A walk
that falls ends at the last good step (held for half a second).  ``.mp4`` needs
imageio + imageio-ffmpeg (``pip install -e ".[video]"``), ``.gif`` only Pillow.

Exit status: 0 written; 2 bad input; 3 no rendering here (no OpenGL: the
message says why in one line; on a headless Linux machine ``MUJOCO_GL=egl``
is the default, see ``mjx_gait._gl``; or imageio-ffmpeg missing for MP4).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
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


def render_cli(design, path: str, prog: str, **kw) -> bool:
    """``render`` inside a bigger run: one line on success or why it was skipped;
    never raises."""
    try:
        o = render(np.asarray(design, float), path, **kw)
    except RenderUnavailable as exc:
        print(f"{prog}: video skipped: {exc}", file=sys.stderr)
        return False
    except Exception as exc:  # noqa: BLE001 - a video never stops a run
        text = " ".join(str(exc).split())[:200]
        print(f"{prog}: video skipped: {type(exc).__name__}: {text}", file=sys.stderr)
        return False
    print(f"wrote {path} (C MuJoCo walk: Y_d {float(o.y_d):.1f} mm, N_s {int(o.n_s)})")
    return True


def _positive(kind):
    def parse(text):
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        if not v > 0:
            raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
        return v

    return parse


def parse_args(argv):
    from mjx_gait.sa import ArgParser

    p = ArgParser(prog="python -m mjx_gait.video", description=__doc__.split("\n\n")[0])
    p.add_argument("--design", required=True, help="preset name or design/results JSON file")
    p.add_argument("--out", default="walk.mp4", help="output .mp4 or .gif (default walk.mp4)")
    p.add_argument("--friction", type=_positive(float), default=0.1, help="floor friction")
    p.add_argument("--restitution", type=_positive(float), default=0.1, help="floor restitution")
    p.add_argument("--fps", type=_positive(float), default=25.0, help="frames per second (25)")
    p.add_argument("--width", type=_positive(int), default=640, help="pixels (640)")
    p.add_argument("--height", type=_positive(int), default=480, help="pixels (480)")
    p.add_argument(
        "--duration", type=_positive(float), default=4.8, help="seconds to simulate (4.8)"
    )
    return p.parse_args(argv)


def main(argv=None) -> int:
    from mjx_gait import floor as floor_lib
    from mjx_gait import results as res

    prog = "python -m mjx_gait.video"
    args = parse_args(argv)
    try:
        design = res.read_design(args.design, bounds=False)
        floor_lib.check_floor(args.friction, args.restitution)
        if os.path.splitext(args.out)[1].lower() not in (".mp4", ".gif"):
            raise ValueError(f"--out {args.out}: must end in .mp4 or .gif")
        res.check_out_dir(os.path.dirname(os.path.abspath(args.out)))
    except ValueError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    try:
        o = render(
            design, args.out, friction=args.friction, restitution=args.restitution,
            fps=args.fps, width=args.width, height=args.height, duration_s=args.duration,
        )  # fmt: skip
    except RenderUnavailable as exc:
        print(f"{prog}: cannot render: {exc}", file=sys.stderr)
        return EXIT_NO_RENDER
    except ValueError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    print(
        f"wrote {args.out}: Y_d {float(o.y_d):.1f} mm, X_d {float(o.x_d):.1f} mm, "
        f"R_d {float(o.r_d):.1f} deg, N_s {int(o.n_s)} (C MuJoCo)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
