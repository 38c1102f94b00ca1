"""``python -m mjx_gait.export``: write a design's servo key frames (CSV or JSON).

    python -m mjx_gait.export --design PRESET|FILE --out FILE [--format csv|json]

17 key frames, t = 0.0 .. 4.8 s every 0.3 s, 10 servo targets [deg] at 0.1°
(``mjx_gait.export``).  The format is ``--format``, or else the suffix of
``--out`` (``.csv`` or ``.json``).  Runs without JAX.
"""

from __future__ import annotations

import os

from mjx_gait import export
from mjx_gait.cli import PRESET_NAMES, ArgParser, describe, fail, load_design

PROG = "python -m mjx_gait.export"


def parse_args(argv):
    p = ArgParser(prog=PROG, description=describe(__doc__))
    p.add_argument(
        "--design", required=True,
        help=f"a preset ({PRESET_NAMES}) or a design or results JSON file (sa, robust)",
    )  # fmt: skip
    p.add_argument("--out", required=True, help="the key-frame file to write (.csv or .json)")
    p.add_argument(
        "--format",
        choices=export.FORMATS,
        default=None,
        help="csv or json (default: --out's suffix)",
    )
    return p.parse_args(argv)


def check_target(path: str) -> None:
    """One-line ``ValueError`` when ``path`` cannot be a file we write."""
    folder = os.path.dirname(os.path.abspath(path))
    if os.path.isdir(path):
        raise ValueError(f"cannot write {path!r}: it is a folder")
    if os.path.exists(folder) and not os.path.isdir(folder):
        raise ValueError(f"cannot write {path!r}: {folder!r} is a file, not a folder")
    if not os.path.isdir(folder):
        raise ValueError(f"cannot write {path!r}: folder {folder!r} does not exist")


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        fmt = args.format or export.format_from_path(args.out)
        check_target(args.out)
        design, source = load_design(args.design)
        export.write_keyframes(args.out, design, fmt, source=args.design)
    except ValueError as exc:
        return fail(PROG, exc)
    except OSError as exc:
        return fail(PROG, f"cannot write {args.out!r}: {exc.strerror or exc}")
    times, _ = export.keyframes(design)
    print(
        f"wrote {args.out}: {len(times)} key frames, t = {times[0]:g} .. {times[-1]:g} s, "
        f"{len(export.SERVOS)} servos [deg], {fmt} (design: {source})"
    )
    return 0
