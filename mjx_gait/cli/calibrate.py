"""``python -m mjx_gait.calibrate``: regenerate the restitution → damping table.

For each target restitution on a grid, bisect (in ln b) the direct-solref
damping b until the C MuJoCo drop test (``mjx_gait.floorcheck``) measures that
restitution back; write the table atomically (default: the shipped
``xml/restitution_calibration.json``).
"""

from __future__ import annotations

import json
import os

from mjx_gait.cli import ArgParser, describe, fail

PROG = "python -m mjx_gait.calibrate"


def main(argv=None) -> int:
    parser = ArgParser(prog=PROG, description=describe(__doc__))
    parser.add_argument("--out", default=None, help="output JSON (default: the shipped table)")
    args = parser.parse_args(argv)
    from mjx_gait import floor as floor_lib
    from mjx_gait import results as res
    from mjx_gait.data import data_dir

    out = args.out or str(data_dir() / floor_lib.CALIBRATION_FILE)
    try:
        res.check_out_dir(os.path.dirname(os.path.abspath(out)))
    except ValueError as exc:
        return fail(PROG, exc)
    from mjx_gait import floorcheck

    table = floorcheck.calibrate()
    res.write_text_atomic(out, json.dumps(table, indent=1) + "\n")
    for e, b in zip(table["restitution"], table["damping"], strict=True):
        print(f"e = {e:5.3f}  ->  b = {b:9.3f} 1/s")
    print(f"wrote {out}")
    return 0
