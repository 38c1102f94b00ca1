"""``python -m mjx_gait.video``: render a design's walk to MP4 or GIF.

    python -m mjx_gait.video --design PRESET|FILE --out walk.mp4
                             [--friction 0.1] [--restitution 0.1] [--fps 25]
                             [--width 640] [--height 480] [--duration 4.8]

The walk is the C MuJoCo reference simulation on one floor, rendered offscreen
with a camera that follows the pelvis (``mjx_gait.video``).  ``.mp4`` needs the
video extra (``pip install -e ".[video]"``: imageio and imageio-ffmpeg); ``.gif``
needs only Pillow.

Exit status: 0 written; 2 bad input; 3 nothing can render here: no OpenGL, or
the video extra missing for MP4 (the message says which, in one line).
"""

from __future__ import annotations

import os
import sys

from mjx_gait.cli import (
    PRESET_NAMES,
    ArgParser,
    describe,
    fail,
    finite_float,
    load_design,
    positive_float,
    positive_int,
)

PROG = "python -m mjx_gait.video"


def parse_args(argv):
    p = ArgParser(prog=PROG, description=describe(__doc__))
    p.add_argument(
        "--design", required=True,
        help=f"a preset ({PRESET_NAMES}) or a design, results or key-frame JSON file",
    )  # fmt: skip
    p.add_argument("--out", default="walk.mp4", help="output .mp4 or .gif (default walk.mp4)")
    p.add_argument("--friction", type=finite_float, default=0.1, help="floor friction (0.1)")
    p.add_argument("--restitution", type=finite_float, default=0.1, help="floor restitution (0.1)")
    p.add_argument("--fps", type=positive_float, default=25.0, help="frames per second (25)")
    p.add_argument("--width", type=positive_int, default=640, help="pixels (640)")
    p.add_argument("--height", type=positive_int, default=480, help="pixels (480)")
    p.add_argument("--duration", type=positive_float, default=4.8, help="seconds to simulate (4.8)")
    return p.parse_args(argv)


def main(argv=None) -> int:
    from mjx_gait import floor as floor_lib
    from mjx_gait import results as res

    args = parse_args(argv)
    try:
        design, source = load_design(args.design, bounds=False)
        floor_lib.check_floor(args.friction, args.restitution)
        if os.path.splitext(args.out)[1].lower() not in (".mp4", ".gif"):
            raise ValueError(f"--out {args.out}: must end in .mp4 or .gif")
        res.check_out_dir(os.path.dirname(os.path.abspath(args.out)))
    except ValueError as exc:
        return fail(PROG, exc)
    from mjx_gait import video

    print(f"design: {source}")
    try:
        o = video.render(
            design, args.out, friction=args.friction, restitution=args.restitution,
            fps=args.fps, width=args.width, height=args.height, duration_s=args.duration,
        )  # fmt: skip
    except video.RenderUnavailable as exc:
        print(f"{PROG}: cannot render: {' '.join(str(exc).split())}", file=sys.stderr)
        return video.EXIT_NO_RENDER
    except ValueError as exc:
        return fail(PROG, exc)
    print(
        f"wrote {args.out}: Y_d {float(o.y_d):.1f} mm, X_d {float(o.x_d):.1f} mm, "
        f"R_d {float(o.r_d):.1f} deg, N_s {int(o.n_s)} (C MuJoCo)"
    )
    return 0
