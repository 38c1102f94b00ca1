"""Restitution on this floor: landing speeds, the plastic threshold and the sweep (C MuJoCo).

    python benchmarks/restitution.py [--json]

What restitution μ₂ (the paper's second uncertain factor, nominal 0.1, σ 0.01) does to the
bundled biped, measured in C MuJoCo (float64, one thread):

1. **Landing speeds.**  ``mjx-sa0`` and ``mjx-ro0`` walk the full 4.8 s on the nominal floor
   (0.1, 0.1) through the package's own C rollout, ``mg.simulate_reference``.  A MuJoCo control
   callback (``mujoco.set_mjcb_control``, which reads the state and writes nothing; the outcome is
   checked to be bit for bit the one without it) sees every physics step's contacts and records:
   - *sole touchdowns*: a sole geom that touches the floor (any contact of its floor pair) after
     a physics step without one: the approach speed of the contact point(s) along the contact
     normal (the fastest if several corners touch at once), and the sole centre's vertical speed;
   - *corner touchdowns*: every corner of a sole box that starts to touch (a heel strike is
     followed by its foot slap, whose corners land at their own speeds).
   The speeds are those of the first physics step that carries the contact (1 ms after the
   touch at most).  Per design: count, median, 90th percentile and max [m/s].  The touchdowns
   are also counted on floors of e = 0.02 ... 0.5 (a bounce would add touchdowns).
2. **Plastic threshold.**  The package's drop test (``floorcheck.drop_test_xml``: a 0.1 kg box
   dropped flat with its bottom ``height_m`` above the robot's floor, from rest) at restitution
   e ∈ {0.05, 0.07, 0.1, 0.13, 0.2, 0.3, 0.5}, from heights v²/2g for impact speeds v of 0.05
   to 2 m/s.  Newton's ratio is the rebound speed (the box's upward speed when its bottom rises
   through the floor's surface again) over the impact speed (its downward speed when the bottom
   first goes through it), both taken from the physics step that crosses; 0 when the box never
   leaves the floor.  For each e, the impact speed below which the rebound is zero is bisected
   (in ln v) to 2 %.  ``floorcheck.measure_restitution_c`` at the calibration height (50 mm,
   ≈ 1 m/s) is shown as the check that the floor is the calibrated one (its apex formula counts
   the rise from the resting compression, so it reads a little above Newton's ratio).
3. **Sweep.**  Y_d, X_d, R_d (and N_s) of both designs at restitution 0.07, 0.08, ..., 0.13
   (mean ± 3σ), friction 0.1, and the largest change against 0.1; also a secant slope
   (Y(0.11) − Y(0.09)) / 0.02 and the first-order spread it implies at σ = 0.01.  A few
   restitutions far outside the uncertain range (0.02 ... 0.5) are shown for contrast, and
   e = 0.1 ± 1e-5 ... 1e-3 for the size of the jumps a tiny change already makes.
4. **Against friction.**  The same range (0.07–0.13) of friction at restitution 0.1, and the
   spread (falls; standard deviation of the runs that stay up) over 64 normal quantiles
   (σ 0.01) of each parameter alone, the other nominal.

Prints a Markdown report; ``--json`` ends it with one JSON line holding every figure.  About
300 rollouts of 4.8 s: about a minute on one core.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import time
from statistics import NormalDist

for _var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
os.environ.setdefault(
    "XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
)

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

import mjx_gait as mg  # noqa: E402
from mjx_gait import floor as floor_lib  # noqa: E402
from mjx_gait import floorcheck  # noqa: E402

DESIGNS = ("mjx-sa0", "mjx-ro0")
FRICTION = 0.1
NOMINAL_E = 0.1
SIGMA_E = 0.01
SWEEP_E = (0.07, 0.08, 0.09, 0.1, 0.11, 0.12, 0.13)
FAR_E = (0.02, 0.05, 0.2, 0.3, 0.5)
LANDING_E = (0.02, 0.07, 0.1, 0.13, 0.3, 0.5)  #: touchdown counts on these floors
HOP_S = 0.05  #: a sole touchdown after less than this [s] in the air counts as short
SMALL_STEPS = (-1e-3, -1e-4, -1e-5, 1e-5, 1e-4, 1e-3)  #: e = 0.1 + these
SWEEP_MU = (0.07, 0.08, 0.09, 0.11, 0.12, 0.13)  #: friction, for contrast
N_SAMPLES = 64  #: normal quantiles (i + ½)/64 of one parameter, the other nominal
N_OUTPUT_STEPS = 240
DROP_E = (0.05, 0.07, 0.1, 0.13, 0.2, 0.3, 0.5)
DROP_V = (0.05, 0.1, 0.2, 0.5, 1.0, 2.0)
G = floorcheck.GRAVITY
SOLES = ("r_sole", "l_sole")
FLOOR_GEOM = "floor"


def _commit() -> str:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=HERE, capture_output=True, text=True
        )
        return out.stdout.strip() or "unknown"
    except OSError:
        return "unknown"


# ------------------------------------------------------------------ 1. landing speeds


def _box_corners(half) -> np.ndarray:
    sx, sy, sz = half
    return np.array([[a * sx, b * sy, c * sz] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)])


class LandingRecorder:
    """A ``mjcb_control`` callback that records sole and corner touchdowns; reads only.

    MuJoCo calls it once per ``mj_step``, inside ``mj_forward`` after collision detection and
    the velocity stage, so ``data.contact`` and the bodies' velocities are those of the state
    the step starts from.
    """

    def __init__(self, m: mujoco.MjModel):
        self.floor = m.geom(FLOOR_GEOM).id
        self.soles = [m.geom(n).id for n in SOLES]
        self.corners = {g: _box_corners(m.geom_size[g]) for g in self.soles}
        self.step = 0
        self.touching = {g: None for g in self.soles}  # None: not yet seen (the first state)
        self.corner_touching = {g: set() for g in self.soles}
        self.lift_t = {g: -math.inf for g in self.soles}
        self.soles_down: list[dict] = []
        self.corners_down: list[dict] = []
        self._vel = np.zeros(6)

    def _point_speed(self, m, d, g, local) -> tuple[float, float]:
        """(approach speed along +z into the floor of the sole point ``local``, its centre's)."""
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_GEOM, g, self._vel, 0)
        w, v = self._vel[:3], self._vel[3:]  # world frame, linear velocity at the geom centre
        r = d.geom_xmat[g].reshape(3, 3) @ local
        vp = v + np.cross(w, r)
        return float(-vp[2]), float(-v[2])

    def __call__(self, m, d):
        self.step += 1
        found = {g: [] for g in self.soles}
        for i in range(d.ncon):
            c = d.contact[i]
            if c.geom1 == self.floor and c.geom2 in found:
                found[c.geom2].append(c)
            elif c.geom2 == self.floor and c.geom1 in found:
                found[c.geom1].append(c)
        first_step = self.step == 1
        for g, cons in found.items():
            xmat = d.geom_xmat[g].reshape(3, 3)
            now = set()
            for c in cons:  # the box corner each box-plane contact stands for
                local = xmat.T @ (c.pos - d.geom_xpos[g])
                now.add(int(np.argmin(np.linalg.norm(self.corners[g] - local, axis=1))))
            t = self.step * m.opt.timestep
            new = now - self.corner_touching[g]
            if not first_step:
                for k in sorted(new):
                    sp, _ = self._point_speed(m, d, g, self.corners[g][k])
                    self.corners_down.append({"t": t, "sole": m.geom(g).name, "speed": sp})
                if now and not self.touching[g]:
                    speeds = [self._point_speed(m, d, g, self.corners[g][k]) for k in now]
                    self.soles_down.append(
                        {
                            "t": t,
                            "sole": m.geom(g).name,
                            "speed": max(s for s, _ in speeds),
                            "centre_speed": speeds[0][1],
                            "corners": len(now),
                            "air_s": t - self.lift_t[g] if self.lift_t[g] > -math.inf else None,
                        }
                    )
                if self.touching[g] and not now:
                    self.lift_t[g] = t
            self.touching[g] = bool(now)
            self.corner_touching[g] = now


def _stats(x) -> dict:
    x = np.asarray(x, float)
    if x.size == 0:
        return {"count": 0, "median": math.nan, "p90": math.nan, "max": math.nan}
    return {
        "count": int(x.size),
        "median": float(np.median(x)),
        "p90": float(np.percentile(x, 90)),
        "max": float(x.max()),
    }


def _record(name: str, restitution: float) -> tuple[LandingRecorder, object]:
    """The package's C rollout of preset ``name`` on (0.1, ``restitution``), recorded."""
    m = mg.load_model(FRICTION, restitution)
    rec = LandingRecorder(m)
    mujoco.set_mjcb_control(rec)
    try:
        out = mg.simulate_reference(mg.PRESETS[name], FRICTION, restitution, model=m)
    finally:
        mujoco.set_mjcb_control(None)
    return rec, out


def landing_speeds(name: str) -> dict:
    rec, out = _record(name, NOMINAL_E)
    plain = mg.simulate_reference(mg.PRESETS[name], FRICTION, NOMINAL_E)
    same = all(
        float(getattr(out, f)) == float(getattr(plain, f)) for f in ("y_d", "x_d", "r_d", "n_s")
    )
    if not same:
        raise RuntimeError(f"{name}: the recording callback changed the rollout")
    floors = {}
    for e in LANDING_E:
        r, o = (rec, out) if e == NOMINAL_E else _record(name, e)
        floors[e] = {
            "n_s": int(o.n_s),
            "sole_touchdowns": len(r.soles_down),
            "short": sum(1 for x in r.soles_down if x["air_s"] is not None and x["air_s"] < HOP_S),
            "corner_touchdowns": len(r.corners_down),
            "corner_max": max((x["speed"] for x in r.corners_down), default=math.nan),
        }
    return {
        "n_s": int(out.n_s),
        "physics_steps": rec.step,
        "sole": _stats([e["speed"] for e in rec.soles_down]),
        "sole_centre": _stats([e["centre_speed"] for e in rec.soles_down]),
        "corner": _stats([e["speed"] for e in rec.corners_down]),
        "sole_events": [
            {k: (round(v, 5) if isinstance(v, float) else v) for k, v in e.items()}
            for e in rec.soles_down
        ],
        "floors": floors,
    }


# ------------------------------------------------------------ 2. drop tests, threshold


def drop(e: float, v: float) -> dict:
    """Drop the floorcheck box at restitution ``e`` from the height that gives impact speed ``v``.

    Returns the measured impact and rebound speeds [m/s] and their ratio (0: no rebound).
    """
    height = v * v / (2 * G)
    m = mujoco.MjModel.from_xml_string(floorcheck.drop_test_xml(e, height_m=height))
    d = mujoco.MjData(m)
    hz = floor_lib.DROP_BOX_HALF_M[2]
    dt = m.opt.timestep
    n = int(round((math.sqrt(2 * height / G) + 0.3) / dt))
    v_in = None
    for _ in range(n):
        mujoco.mj_step(m, d)
        z, vz = d.qpos[2] - hz, d.qvel[2]
        if v_in is None:
            if z < 0:
                v_in = -vz  # the step that went through the surface
        elif z >= 0:
            v_out = max(vz, 0.0)  # rose through the surface again: the rebound
            return {"v_in": float(v_in), "v_out": float(v_out), "ratio": float(v_out / v_in)}
    return {"v_in": float(v_in), "v_out": 0.0, "ratio": 0.0}


def threshold(e: float, lo: float = 0.01, hi: float = 10.0, rel: float = 0.02) -> dict:
    """Impact speed [m/s] below which the box of ``drop`` does not leave the floor."""
    if drop(e, hi)["v_out"] <= 0 or drop(e, lo)["v_out"] > 0:
        return {"v": math.nan, "lo": lo, "hi": hi}
    while hi / lo > 1 + rel:
        mid = math.sqrt(lo * hi)
        if drop(e, mid)["v_out"] > 0:
            hi = mid
        else:
            lo = mid
    return {"v": math.sqrt(lo * hi), "lo": lo, "hi": hi}


def plastic_threshold() -> dict:
    rows = {}
    for e in DROP_E:
        rows[e] = {
            "drops": {v: drop(e, v) for v in DROP_V},
            "floorcheck_e_50mm": floorcheck.measure_restitution_c(e),
            "threshold": threshold(e),
        }
    return rows


# ------------------------------------------------------------------------ 3. sweep

KEYS = ("y_d", "x_d", "r_d")


def _run(design, friction: float, restitution: float) -> dict:
    o = mg.simulate_reference(design, friction, restitution)
    return {"y_d": float(o.y_d), "x_d": float(o.x_d), "r_d": float(o.r_d), "n_s": int(o.n_s)}


def _max_change(rows, ref) -> dict:
    return {k: max(abs(r[k] - ref[k]) for r in rows) for k in KEYS}


def _spread(rows) -> dict:
    up = [r for r in rows if r["n_s"] == N_OUTPUT_STEPS]
    sd = {k: float(np.std([r[k] for r in up], ddof=1)) if len(up) > 1 else math.nan for k in KEYS}
    return {"samples": len(rows), "falls": len(rows) - len(up), "sd_standing": sd}


def sweep() -> dict:
    quantiles = [NormalDist().inv_cdf((i + 0.5) / N_SAMPLES) for i in range(N_SAMPLES)]
    out = {}
    for name in DESIGNS:
        design = mg.PRESETS[name]
        rows = {e: _run(design, FRICTION, e) for e in sorted(set(SWEEP_E) | set(FAR_E))}
        ref = rows[NOMINAL_E]
        small = {d: _run(design, FRICTION, NOMINAL_E + d) for d in SMALL_STEPS}
        friction = {f: _run(design, f, NOMINAL_E) for f in SWEEP_MU}
        e_samples = [_run(design, FRICTION, NOMINAL_E + SIGMA_E * q) for q in quantiles]
        mu_samples = [_run(design, FRICTION + SIGMA_E * q, NOMINAL_E) for q in quantiles]
        slope = {k: (rows[0.11][k] - rows[0.09][k]) / 0.02 for k in KEYS}
        out[name] = {
            "rows": rows,
            "max_change_in_range": _max_change([rows[e] for e in SWEEP_E], ref),
            "secant_slope_per_unit": slope,
            "secant_times_sigma": {k: abs(v) * SIGMA_E for k, v in slope.items()},
            "small_steps": small,
            "max_change_small_steps": _max_change(small.values(), ref),
            "friction_rows": friction,
            "friction_n_s": [friction[f]["n_s"] for f in SWEEP_MU],
            "max_change_friction": _max_change(friction.values(), ref),
            "sampled_restitution": _spread(e_samples),
            "sampled_friction": _spread(mu_samples),
        }
    return out


# ----------------------------------------------------------------------- report


def _f(x, nd=3) -> str:
    return "—" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{nd}f}"


def report(fig: dict) -> str:
    lines = [
        "# Restitution on the bundled floor (C MuJoCo, float64)",
        "",
        f"commit {fig['commit']}, MuJoCo {fig['mujoco']}, {fig['machine']}, "
        f"run time {fig['run_time_s']:.0f} s",
        "",
        "## 1. Landing speeds at the nominal floor (0.1, 0.1), full 4.8 s",
        "",
        "Approach speed along the floor normal at touchdown [m/s]: *sole* = a sole geom that "
        "starts to touch (its fastest touching corner), *centre* = that sole's centre, *corner* "
        "= every sole corner that starts to touch.",
        "",
        "| design | N_s | touchdowns | median | p90 | max | centre median | centre max "
        "| corner touchdowns | corner median | corner p90 | corner max |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, r in fig["landing"].items():
        s, c, k = r["sole"], r["sole_centre"], r["corner"]
        lines.append(
            f"| {name} | {r['n_s']} | {s['count']} | {_f(s['median'])} | {_f(s['p90'])} "
            f"| {_f(s['max'])} | {_f(c['median'])} | {_f(c['max'])} | {k['count']} "
            f"| {_f(k['median'])} | {_f(k['p90'])} | {_f(k['max'])} |"
        )
    lines += [
        "",
        f"Touchdowns on other floors (friction 0.1); *short* counts the sole touchdowns after less "
        f"than {HOP_S * 1000:.0f} ms in the air:",
        "",
        "| design | e | N_s | sole touchdowns | short | corner touchdowns | corner max m/s |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, r in fig["landing"].items():
        for e, f in r["floors"].items():
            lines.append(
                f"| {name} | {e:g} | {f['n_s']} | {f['sole_touchdowns']} | {f['short']} "
                f"| {f['corner_touchdowns']} | {_f(f['corner_max'])} |"
            )
    lines += [
        "",
        "## 2. Drop test: Newton's ratio (rebound / impact speed) against impact speed",
        "",
        "| e (calibrated) | floorcheck e at 50 mm | "
        + " | ".join(f"{v:g} m/s" for v in DROP_V)
        + " | no rebound below [m/s] |",
        "|---" * (len(DROP_V) + 3) + "|",
    ]
    for e, r in fig["drop"].items():
        th = r["threshold"]
        lines.append(
            f"| {e:g} | {_f(r['floorcheck_e_50mm'])} | "
            + " | ".join(_f(r["drops"][v]["ratio"]) for v in DROP_V)
            + f" | {_f(th['v'], 2)} ({_f(th['lo'], 3)}–{_f(th['hi'], 3)}) |"
        )
    first = fig["drop"][DROP_E[0]]["drops"]
    lines += [
        "",
        "Measured impact speeds [m/s] (drop heights v²/2g): "
        + ", ".join(f"{first[v]['v_in']:.3f}" for v in DROP_V),
        "",
        "## 3. Sweep over restitution (friction 0.1)",
        "",
    ]
    for name, r in fig["sweep"].items():
        lines += [
            f"### {name}",
            "",
            "| e | N_s | Y_d mm | X_d mm | R_d ° |",
            "|---|---|---|---|---|",
        ]
        for e, o in r["rows"].items():
            mark = "" if e in SWEEP_E else " (outside the range)"
            lines.append(
                f"| {e:g}{mark} | {o['n_s']} | {o['y_d']:.3f} | {o['x_d']:.3f} | {o['r_d']:.3f} |"
            )
        dm, sl, sg = r["max_change_in_range"], r["secant_slope_per_unit"], r["secant_times_sigma"]
        ds = r["max_change_small_steps"]
        lines += [
            "",
            f"- Largest change against e = 0.1 over 0.07–0.13: Y_d {dm['y_d']:.3f} mm, "
            f"X_d {dm['x_d']:.3f} mm, R_d {dm['r_d']:.3f}°.",
            f"- Over e = 0.1 ± 1e-5 … 1e-3 (steps {', '.join(f'{d:g}' for d in SMALL_STEPS)}): "
            f"Y_d {ds['y_d']:.3f} mm, X_d {ds['x_d']:.3f} mm, R_d {ds['r_d']:.3f}°.",
            f"- Secant slope (0.09 → 0.11): {sl['y_d']:.2f} mm, {sl['x_d']:.2f} mm, "
            f"{sl['r_d']:.3f}° per unit e; × σ 0.01: {sg['y_d']:.4f} mm, {sg['x_d']:.4f} mm, "
            f"{sg['r_d']:.4f}°.",
            "",
        ]
    lines += [
        "## 4. Restitution against friction",
        "",
        f"Max change against the nominal floor over 0.07–0.13 of one parameter (the other "
        f"nominal), and the spread over {N_SAMPLES} normal quantiles (σ 0.01) of one parameter: "
        "falls, and the standard deviation of the samples that stay up.",
        "",
        "| design | parameter | N_s over the range | max ΔY_d mm | max ΔX_d mm | max ΔR_d ° "
        "| falls | sd Y_d mm | sd X_d mm | sd R_d ° |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, r in fig["sweep"].items():
        e_ns = [r["rows"][e]["n_s"] for e in SWEEP_E]
        for label, dm, ns, sp in (
            ("restitution", r["max_change_in_range"], e_ns, r["sampled_restitution"]),
            ("friction", r["max_change_friction"], r["friction_n_s"], r["sampled_friction"]),
        ):
            sd = sp["sd_standing"]
            lines.append(
                f"| {name} | {label} | {min(ns)}–{max(ns)} | {dm['y_d']:.3f} | {dm['x_d']:.3f} "
                f"| {dm['r_d']:.3f} | {sp['falls']}/{sp['samples']} | {_f(sd['y_d'])} "
                f"| {_f(sd['x_d'])} | {_f(sd['r_d'])} |"
            )
    lines.append("")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--json", action="store_true", help="end with one JSON line")
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    fig = {
        "commit": _commit(),
        "mujoco": mujoco.__version__,
        "machine": f"{platform.machine()}, 1 thread",
        "landing": {name: landing_speeds(name) for name in DESIGNS},
        "drop": plastic_threshold(),
        "sweep": sweep(),
    }
    fig["run_time_s"] = time.perf_counter() - t0
    print(report(fig))
    if args.json:
        print(json.dumps(fig, default=float))
    return 0


if __name__ == "__main__":
    import _entry

    sys.exit(_entry.run(main))
