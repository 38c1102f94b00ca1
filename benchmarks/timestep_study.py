"""Timestep convergence study of the bundled robot (C MuJoCo, float64).

    python benchmarks/timestep_study.py

For each reference design, simulates the full 4.8 s at physics timesteps of
2, 1, 0.5 and 0.25 ms (the floor's stiffness and damping fixed, so the
continuous-time model is the same) and prints how much Y_d, X_d [mm] and
R_d [deg] change when the timestep is halved.  The criterion (issue "Physics
core"): halving the chosen timestep changes Y_d and X_d by < 2 mm and R_d by
< 0.5°.  A 1e-6 friction perturbation is shown as well: where it moves the
outputs as much as halving the timestep, the gait is chaotic at that level and
no timestep makes it converge pointwise.
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests"))

from conftest import STAND_SWAY, WALKER, blend  # noqa: E402

import mjx_gait as mg  # noqa: E402

TIMESTEPS_MS = (2.0, 1.0, 0.5, 0.25)
TOL = np.array([2.0, 2.0, 0.5])  # Y_d, X_d [mm], R_d [deg]

DESIGNS = {
    "paper-initial": mg.PRESETS["paper-initial"],
    "paper-sa483": mg.PRESETS["paper-sa483"],
    "paper-ro738": mg.PRESETS["paper-ro738"],
    "stand-sway": STAND_SWAY,
    "walker-0.25": blend(WALKER, 0.25),
    "walker-0.5": blend(WALKER, 0.5),
    "walker-0.75": blend(WALKER, 0.75),
    "walker": WALKER,
    "sa483-0.25": blend(mg.PRESETS["paper-sa483"], 0.25),
    "ro738-0.5": blend(mg.PRESETS["paper-ro738"], 0.5),
}


def outputs(design, dt_ms, friction=0.1):
    m = mg.load_model(friction, 0.1, timestep_s=dt_ms / 1000)
    o = mg.simulate_reference(design, friction, 0.1, model=m)
    return np.array([o.y_d, o.x_d, o.r_d]), int(o.n_s)


def main(argv=None) -> int:
    argparse.ArgumentParser(description=__doc__.split("\n\n")[0]).parse_args(argv)  # --help
    print(
        f"{'design':14s} {'N_s':>4s} "
        + " ".join(
            f"{'d(' + f'{a:g}->{b:g}' + ')':>22s}"
            for a, b in zip(TIMESTEPS_MS, TIMESTEPS_MS[1:], strict=False)
        )
        + "   1e-6 friction"
    )
    print(f"{'':14s} {'':4s} " + " ".join(f"{'dY    dX    dR':>22s}" for _ in TIMESTEPS_MS[1:]))
    chosen_ok = True
    for name, design in DESIGNS.items():
        res = [outputs(design, dt) for dt in TIMESTEPS_MS]
        ns = [r[1] for r in res]
        diffs = [np.abs(res[i + 1][0] - res[i][0]) for i in range(len(res) - 1)]
        base, _ = res[1]
        pert, _ = outputs(design, 1.0, friction=0.1 + 1e-6)
        ok = bool(np.all(diffs[1] < TOL)) and ns[1] == ns[2]
        chosen_ok &= ok
        cells = " ".join(f"{d[0]:6.2f}{d[1]:6.2f}{d[2]:6.2f}    " for d in diffs)
        dp = np.abs(pert - base)
        print(
            f"{name:14s} {ns[1]:4d} {cells} {dp[0]:6.3f}{dp[1]:6.3f}{dp[2]:6.3f}"
            f"   {'ok' if ok else 'NOT converged at 1 ms'}"
        )
    print("criterion at the chosen 1 ms (1 -> 0.5 ms): dY, dX < 2 mm, dR < 0.5 deg, same N_s")
    return 0 if chosen_ok else 1


if __name__ == "__main__":
    import _entry

    sys.exit(_entry.run(main))
