"""Calibrate the floor's restitution → contact damping map by drop tests (SPEC §5).

Run ``python -m mjx_gait.calibrate`` to regenerate
``xml/restitution_calibration.json``: for each target restitution on a grid,
bisect (in ln b) the direct-solref damping b until the C MuJoCo drop test of
``floor.drop_test_xml`` measures that restitution back.  The same measuring
functions are used by the physics tests, in C and in MJX.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys

import mujoco

from mjx_gait import floor as floor_lib
from mjx_gait.floorcheck import measure_restitution_c

TARGETS = (0.02, 0.04, 0.06, 0.08, 0.1, 0.125, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.5, 0.6, 0.7, 0.8)


def calibrate(targets=TARGETS, robot: mujoco.MjModel | None = None, iters: int = 40) -> dict:
    """Bisect ln b for each target restitution; return the table as a dict."""
    k = floor_lib.FLOOR_STIFFNESS
    damping = []
    for e in targets:
        lo, hi = math.log(1.0), math.log(5000.0)  # e(b) decreases with b
        for _ in range(iters):
            mid = 0.5 * (lo + hi)
            if measure_restitution_c(solref=(-k, -math.exp(mid)), robot=robot) > e:
                lo = mid
            else:
                hi = mid
        damping.append(math.exp(0.5 * (lo + hi)))
    return {
        "description": (
            "Floor contact damping b [1/s] (direct solref = (-k, -b)) that gives restitution e "
            "in the drop test of mjx_gait.floor.drop_test_xml; regenerate with "
            "python -m mjx_gait.calibrate"
        ),
        "stiffness": k,
        "drop_height_m": floor_lib.DROP_HEIGHT_M,
        "timestep_s": float((robot or _robot()).opt.timestep),
        "mujoco_version": mujoco.__version__,
        "restitution": list(targets),
        "damping": [round(b, 6) for b in damping],
    }


def _robot() -> mujoco.MjModel:
    from mjx_gait.model import default_xml_path

    return mujoco.MjModel.from_xml_path(default_xml_path())


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m mjx_gait.calibrate", description=__doc__)
    parser.add_argument("--out", default=None, help="output JSON (default: the shipped table)")
    args = parser.parse_args(argv)
    from mjx_gait.model import default_xml_path

    out = args.out or os.path.join(os.path.dirname(default_xml_path()), floor_lib.CALIBRATION_FILE)
    table = calibrate()
    tmp = out + ".tmp"
    with open(tmp, "w") as f:
        json.dump(table, f, indent=1)
        f.write("\n")
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, out)
    for e, b in zip(table["restitution"], table["damping"], strict=True):
        print(f"e = {e:5.3f}  ->  b = {b:9.3f} 1/s")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
