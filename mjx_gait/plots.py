"""The paper's figures (Figs. 5–17) from designs and results documents.

Every function here draws from data and simulates nothing (``mjx_gait.study`` computes
what needs an evaluator: centre-of-mass trajectories, sweeps).  Every ``*_figure``
function takes plain data (designs as (4, 5) arrays [deg], results dicts as written by
``python -m mjx_gait.sa`` / ``.robust``, ``study`` grids and sweep documents) and returns
a ``matplotlib.figure.Figure``.  They use matplotlib's object API, never
``pyplot``, so they need no GUI and never touch the user's backend; in a
notebook a returned figure is shown inline.  ``write_figures(doc, out_dir, com=)``
writes all figures of a results document as PNGs, each atomically (``study.write_figures``
simulates Fig. 5's trajectories first):

===================  =======================================================
file                 content
===================  =======================================================
fig05_com.png        centre-of-mass trajectory seen from above (Fig. 5)
fig06_gf1.png ...    one cycle of GF_1..GF_4 of the start and the best
fig09_gf4.png        deterministic design (Figs. 6–9)
fig10_yd.png         robust history: μ_Yd ± 3σ per new best (Fig. 10)
fig11_xd.png         ... μ_Xd ± 3σ (Fig. 11)
fig12_rd.png         ... μ_Rd ± 3σ (Fig. 12)
fig13_gf1.png ...    one cycle of GF_1..GF_4, deterministic vs robust
fig16_gf4.png        optimum (Figs. 13–16)
fig17_knee_ankle.png knee and ankle pitch commands over the run (Fig. 17)
fosm_vs_mc.png       σ of every output by FOSM and by Monte Carlo
===================  =======================================================

An SA results file gives Figs. 5–9; a robust one all of them (Figs. 10–17
and ``fosm_vs_mc.png`` need the robust stage and its validation).

``write_sweep_figures(sweeps, out_dir)`` draws a sweeps document (``study.parameter_sweeps``:
named designs on one-parameter sweeps over mean ± 3σ; ``study.write_sweep_figures``
simulates and calls it) and writes (each atomically):

=======================  ===================================================
file                     content
=======================  ===================================================
sweep_friction.png       Y_d, X_d, R_d against friction over μ ± 3σ, with
                         FOSM's tangent line and its ±3σ band drawn over the
                         samples: where the linear estimate fails
sweep_restitution.png    ... against restitution
sweeps.json              the data of both (``study.parameter_sweep``)
=======================  ===================================================

(one ``sweep_<parameter>.png`` per swept parameter).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping

import numpy as np
from matplotlib.figure import Figure

from mjx_gait import gait, results
from mjx_gait.outcome import LABELS, OUTPUTS, UNITS

DPI = 110

#: file name of every figure ``write_figures`` may write, in order
FIGURE_FILES = (
    "fig05_com.png",
    *(f"fig{6 + i:02d}_gf{i + 1}.png" for i in range(4)),
    "fig10_yd.png",
    "fig11_xd.png",
    "fig12_rd.png",
    *(f"fig{13 + i:02d}_gf{i + 1}.png" for i in range(4)),
    "fig17_knee_ankle.png",
    "fosm_vs_mc.png",
)
SA_FIGURES = FIGURE_FILES[:5]  #: what an SA results file gives


def _figure(width=6.4, height=4.2, **kw) -> Figure:
    return Figure(figsize=(width, height), layout="constrained", **kw)


def named_designs(designs) -> dict:
    """Designs by name for a figure's legend: a mapping as it is, one (4, 5) design as
    ``design``, a batch (B, 4, 5) as ``design 0``, ``design 1``, ..."""
    if isinstance(designs, Mapping):
        return {str(k): np.asarray(v, float) for k, v in designs.items()}
    d = np.asarray(designs, float)
    if d.shape == (4, 5):
        return {"design": d}
    return {f"design {i}": x for i, x in enumerate(d)}


# ------------------------------------------------------------------ Fig. 5


def com_figure(trajectories: Mapping, title: str | None = None) -> Figure:
    """Fig. 5: the centre of mass seen from above, one line per named trajectory
    ((T, 3) [mm] each, e.g. ``study.com_trajectories``); X sideways (robot's right), Y forward."""
    fig = _figure(5.2, 5.2)
    ax = fig.add_subplot()
    for name, c in trajectories.items():
        c = np.asarray(c, float)
        x, y = c[:, 0] - c[0, 0], c[:, 1] - c[0, 1]
        (line,) = ax.plot(x, y, label=name)
        ax.plot(x[0], y[0], "o", color=line.get_color(), ms=5)
        ax.plot(x[-1], y[-1], "s", color=line.get_color(), ms=5)
    ax.set_xlabel("X (sideways, + = robot's right) [mm]")
    ax.set_ylabel("Y (forward) [mm]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(title="o start, □ end", fontsize="small")
    ax.set_title(title or "Centre of mass seen from above (Fig. 5)")
    return fig


# ------------------------------------------------------------- Figs. 6-9, 13-16


def gait_function_cycle(design, i: int, n: int = 241):
    """One 1.2 s cycle of GF_i (i = 1..4): (t (n,), GF (n,)) [s, deg], and the key
    poses (t_k = 0, 0.3, ..., 1.2 s) as the servo is sent them: rounded to its 0.1°,
    and for the knee (GF_3) clamped at 0 (Eqs. 10–11)."""
    t = np.linspace(0.0, gait.CYCLE_S, n)
    g = np.asarray(gait.gait_function(np.asarray(design, float), t))[:, i - 1]
    tk = np.arange(5) * gait.CONTROL_DT_S
    gk = np.asarray(gait.gait_function(np.asarray(design, float), tk))[:, i - 1]
    gk = np.round(gk / gait.RESOLUTION_DEG) * gait.RESOLUTION_DEG
    if i == 3:
        gk = np.maximum(gk, 0.0)
    return t, g, tk, gk


def _gait_axes(ax, designs: dict, i: int, legend: bool = True):
    for name, d in designs.items():
        t, g, tk, gk = gait_function_cycle(d, i)
        (line,) = ax.plot(t, g, label=f"{name}: GF_{i}(t)")
        ax.plot(tk, gk, "o--", color=line.get_color(), ms=5, lw=0.8, alpha=0.8,
                label=f"{name}: key poses (servo command)")  # fmt: skip
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"GF_{i} [deg]")
    ax.set_xticks(np.arange(5) * gait.CONTROL_DT_S)
    ax.grid(True, alpha=0.3)
    if legend:
        ax.legend(fontsize="x-small")


def gait_function_figure(designs, i: int, title: str | None = None) -> Figure:
    """Figs. 6–9 / 13–16: one cycle of GF_i (i = 1..4) of each named design, the
    continuous Eq. 1 curve and the key poses sampled every 0.3 s (which the servo
    follows at constant speed, dashed)."""
    if i not in (1, 2, 3, 4):
        raise ValueError(f"gait function index must be 1..4, got {i}")
    fig = _figure()
    ax = fig.add_subplot()
    _gait_axes(ax, named_designs(designs), i)
    joints = ("hip and ankle roll", "hip pitch", "knee", "ankle pitch")[i - 1]
    ax.set_title(title or f"A cycle of gait function GF_{i}(t) ({joints})")
    return fig


def gait_functions_figure(designs, title: str | None = None) -> Figure:
    """All four gait functions of each named design in a 2 × 2 grid."""
    fig = _figure(10, 6.5)
    axes = fig.subplots(2, 2)
    designs = named_designs(designs)
    for i, ax in enumerate(axes.ravel(), start=1):
        _gait_axes(ax, designs, i, legend=i == 1)
    fig.suptitle(title or "One cycle of each gait function (Eq. 1) and its key poses")
    return fig


# ---------------------------------------------------------------- Figs. 10-12


def history_figure(history: list, output: str = "y_d", k: float = 3.0, title=None) -> Figure:
    """Figs. 10–12: μ ± kσ of ``output`` (y_d, x_d or r_d) at every new best robust
    feasible design of a robust run's history (``results["robust"]["history"]``)."""
    if output not in OUTPUTS:
        raise ValueError(f"output must be one of {', '.join(OUTPUTS)}, got {output!r}")
    it = np.array([r["iteration"] for r in history], float)
    mu = np.array([_nan(r.get(output)) for r in history], float)
    sd = np.array([_nan(r.get(f"sigma_{output}")) for r in history], float)
    fig = _figure()
    ax = fig.add_subplot()
    unit, label = UNITS[output], LABELS[output]
    if len(history):
        ax.errorbar(it, mu, yerr=k * sd, fmt="o-", capsize=4, label=f"μ ± {k:g}σ (FOSM)")
        ax.fill_between(it, mu - k * sd, mu + k * sd, alpha=0.15)
        ax.legend(fontsize="small")
    else:
        ax.text(0.5, 0.5, "no robust feasible design", ha="center", transform=ax.transAxes)
    if output in ("x_d", "r_d"):
        ax.axhline(0.0, color="k", lw=0.6)
    ax.set_xlabel("iteration (Run)")
    ax.set_ylabel(f"{label} [{unit}]")
    ax.grid(True, alpha=0.3)
    ax.set_title(title or f"Mean of {label} with {k:g}σ at each new robust best")
    return fig


def _nan(v):
    return math.nan if v is None else float(v)


# ------------------------------------------------------------------- Fig. 17

KNEE_ANKLE = {"right knee": 2, "right ankle pitch": 3, "left knee": 7, "left ankle pitch": 8}


def joint_angle_series(design, duration_s: float = gait.DURATION_S, dt_s: float = 0.01):
    """Servo commands of one design over the run: (t (n,) [s], targets (n, 10) [deg])
    by ``joint_targets`` (linear between the key poses)."""
    t = np.arange(int(round(duration_s / dt_s))) * dt_s
    q = np.rad2deg(np.asarray(gait.joint_targets(np.asarray(design, float), dt_s, duration_s)))
    return t, q


def joints_figure(designs, title: str | None = None) -> Figure:
    """Fig. 17: knee and ankle pitch commands [deg] over the 4.8 s run of each named
    design (right leg solid, left leg dashed; key poses every 0.3 s as dots)."""
    designs = named_designs(designs)
    fig = _figure(9, 5.5)
    axes = fig.subplots(2, 1, sharex=True)
    colors = [f"C{i}" for i in range(10)]
    for j, (name, d) in enumerate(designs.items()):
        t, q = joint_angle_series(d)
        kp = np.asarray(gait.key_poses(d))
        tk = np.arange(len(kp)) * gait.CONTROL_DT_S
        for ax, (r, l_) in zip(axes, ((2, 7), (3, 8)), strict=True):
            c = colors[j % len(colors)]
            ax.plot(t, q[:, r], color=c, label=f"{name} right")
            ax.plot(t, q[:, l_], "--", color=c, lw=1, label=f"{name} left")
            ax.plot(tk, kp[:, r], ".", color=c, ms=5)
    axes[0].set_ylabel("knee [deg]")
    axes[1].set_ylabel("ankle pitch [deg]")
    axes[1].set_xlabel("t [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize="x-small", ncol=2)
    fig.suptitle(title or "Comparing knee and ankle joint commands (Fig. 17)")
    return fig


# ------------------------------------------------------------- FOSM vs MC


def validation_figure(validation: Mapping, title: str | None = None) -> Figure:
    """σ of Y_d, X_d, R_d, Z_h of each validated design by FOSM and by Monte Carlo
    (bars; ``results["validation"]``); a missing FOSM σ (nominal fall) is marked n/a."""
    names = list(validation["designs"])
    outputs = list(OUTPUTS)
    fig = _figure(10, 3.8)
    axes = fig.subplots(1, len(outputs))
    x = np.arange(len(names))
    w = 0.38
    for ax, k in zip(axes, outputs, strict=True):
        rows = [validation["designs"][n]["outputs"][k] for n in names]
        fo = np.array([_nan(r["fosm_std"]) for r in rows])
        mc = np.array([_nan(r["mc_std"]) for r in rows])
        ax.bar(x - w / 2, np.nan_to_num(fo), w, label="FOSM σ")
        ax.bar(x + w / 2, np.nan_to_num(mc), w, label="Monte Carlo σ")
        for xi, v in zip(x, fo, strict=True):
            if not np.isfinite(v):
                ax.text(xi - w / 2, 0, "n/a", ha="center", va="bottom", fontsize="x-small")
        ax.set_xticks(x, names, fontsize="small")
        ax.set_ylabel(f"σ of {LABELS[k]} [{UNITS[k]}]")
        ax.grid(True, axis="y", alpha=0.3)
    axes[0].legend(fontsize="x-small")
    feas = ", ".join(f"{n} {validation['designs'][n]['feasible_fraction']:.2f}" for n in names)
    fig.suptitle(
        title
        or f"FOSM vs Monte Carlo spread ({validation['samples']} samples; "
        f"MC feasible fraction: {feas})"
    )
    return fig


# --------------------------------------------------------------- writing


def save_figure(fig: Figure, path: str, dpi: int = DPI) -> str:
    """Write ``fig`` as PNG to ``path`` atomically (old file or the whole new one)."""
    # write_atomic gives the file 0666 & ~umask: a figure to share
    results.write_atomic(path, lambda f: fig.savefig(f, format="png", dpi=dpi), binary=True)
    return path


def figures(doc: Mapping, com: Mapping | None = None) -> dict:
    """All figures of a results document: file name → Figure (see module docstring).

    ``com``: name → (T, 3) centre-of-mass trajectory [mm] for Fig. 5 (e.g. from
    ``study.com_trajectories``); without it Fig. 5 is left out.
    """
    return {name: make() for name, make in _figure_makers(doc, com).items()}


def compared_designs(doc: Mapping) -> dict:
    """The designs a results document's figures compare: ``start`` and ``best``
    (SA), or ``deterministic`` and ``robust`` (robust run; ``robust`` only when its
    stage found a robust-feasible design: ``results.robust_feasible_best``; where it did not
    and the delivery check delivered its best by F, that one as ``robust_best``)."""
    if doc.get("kind") == "robust":
        out = {"deterministic": doc["deterministic"]["best"]["design"]}
        rob = results.robust_feasible_best(doc)
        given = results.final_best(doc)
        if rob is not None:
            out["robust"] = rob["design"]
        elif given is not doc["deterministic"]["best"]:
            out["robust_best"] = given["design"]
        return {k: np.asarray(v, float) for k, v in out.items()}
    return {
        "start": np.asarray(doc["start"]["design"], float),
        "best": np.asarray(doc["best"]["design"], float),
    }


def _figure_makers(doc: Mapping, com: Mapping | None) -> dict:
    robust = doc.get("kind") == "robust"
    designs = compared_designs(doc)
    makers = {}
    if com:
        makers["fig05_com.png"] = lambda: com_figure(com)
    if robust:
        first = {"start": np.asarray(doc["start"]["design"], float),
                 "deterministic": designs["deterministic"]}  # fmt: skip
    else:
        first = designs
    for i in range(1, 5):
        makers[f"fig{5 + i:02d}_gf{i}.png"] = lambda i=i: gait_function_figure(first, i)
    rob = doc.get("robust") if robust else None
    if rob is not None:
        for name, k in (("fig10_yd.png", "y_d"), ("fig11_xd.png", "x_d"), ("fig12_rd.png", "r_d")):
            makers[name] = lambda k=k: history_figure(rob["history"], k)
    if robust and len(designs) > 1:  # a robust design: robust-feasible, or delivered
        for i in range(1, 5):
            makers[f"fig{12 + i:02d}_gf{i}.png"] = lambda i=i: gait_function_figure(designs, i)
        makers["fig17_knee_ankle.png"] = lambda: joints_figure(designs)
    if robust and doc.get("validation"):
        makers["fosm_vs_mc.png"] = lambda: validation_figure(doc["validation"])
    return makers


def write_figures(doc: Mapping, out_dir: str, *, com: Mapping | None = None) -> tuple[list, list]:
    """Write every figure of a results document into ``out_dir`` as PNG (atomically).

    Fig. 5 is drawn from ``com`` (name → (T, 3) centre-of-mass trajectory [mm]) and left
    out without it; ``study.write_figures`` simulates the trajectories and calls this.

    One figure failing does not stop the others.  Returns (paths written,
    one-line error messages).
    """
    os.makedirs(out_dir, exist_ok=True)
    errors, written = [], []
    for name, make in _figure_makers(doc, com).items():
        try:
            fig = make()
            written.append(save_figure(fig, os.path.join(out_dir, name)))
        except Exception as exc:  # noqa: BLE001 - a figure never stops a run
            errors.append(f"{name}: {type(exc).__name__}: {exc}")
    return written, errors


# ------------------------------------------------- studies (notebooks 01, 04)

FIELDS = {**{k: f"{LABELS[k]} [{UNITS[k]}]" for k in OUTPUTS}, "n_s": "N_s [0.02 s steps]",
          "feasible": "feasible (1 = all constraints met)"}  # fmt: skip


def _grid_field(grid, field: str) -> np.ndarray:
    if field == "feasible":
        return np.asarray(grid.feasible, float)
    if field not in FIELDS:
        raise ValueError(f"field must be one of {', '.join(FIELDS)}, got {field!r}")
    return np.asarray(getattr(grid.outcome, field), float)


def _axis_label(grid, name: str) -> str:
    unit = grid.units.get(name, "1")
    return f"{name} [{'-' if unit == '1' else unit}]"


def map_figure(grid, field: str = "y_d", names=None, title: str | None = None) -> Figure:
    """Heat map of ``field`` (y_d, x_d, r_d, z_h, n_s or feasible) over a two-parameter
    ``study.sweep`` grid, one panel per design (``names`` label them)."""
    vals = _grid_field(grid, field)
    if vals.ndim != 3:
        raise ValueError("map_figure needs a sweep over two parameters")
    (ka, a), (kb, b) = grid.axes.items()
    names = list(names) if names is not None else [f"design {i}" for i in range(len(vals))]
    fig = _figure(4.6 * len(vals) + 0.8, 4.2)
    axes = np.atleast_1d(fig.subplots(1, len(vals), sharey=True))
    finite = vals[np.isfinite(vals)]
    lo, hi = (0.0, 1.0) if field == "feasible" else (finite.min(), finite.max())
    cmap = "RdYlGn" if field == "feasible" else "viridis"
    for ax, v, name in zip(axes, vals, names, strict=True):
        im = ax.pcolormesh(a, b, v.T, shading="nearest", cmap=cmap, vmin=lo, vmax=hi)
        ax.set_xlabel(_axis_label(grid, ka))
        ax.set_title(name)
        if len(a) * len(b) <= 36:
            for i, x in enumerate(a):
                for j, y in enumerate(b):
                    txt = ("yes" if v[i, j] else "no") if field == "feasible" else f"{v[i, j]:.0f}"
                    ax.text(x, y, txt, ha="center", va="center", fontsize="x-small", color="w")
    axes[0].set_ylabel(_axis_label(grid, kb))
    fig.colorbar(im, ax=list(axes), label=FIELDS[field])
    fig.suptitle(title or f"{FIELDS[field]} over {ka} × {kb}")
    return fig


def sweep_figure(grid, field: str = "y_d", names=None, title: str | None = None) -> Figure:
    """``field`` against the one parameter of a one-parameter ``study.sweep``, one line
    per design; infeasible points hollow."""
    vals = _grid_field(grid, field)
    if vals.ndim != 2:
        raise ValueError("sweep_figure needs a sweep over one parameter")
    ((k, x),) = grid.axes.items()
    names = list(names) if names is not None else [f"design {i}" for i in range(len(vals))]
    fig = _figure()
    ax = fig.add_subplot()
    for v, ok, name in zip(vals, grid.feasible, names, strict=True):
        (line,) = ax.plot(x, v, "-", label=name)
        ax.plot(x[ok], v[ok], "o", color=line.get_color())
        ax.plot(x[~ok], v[~ok], "o", mfc="none", color=line.get_color())
    ax.set_xlabel(_axis_label(grid, k))
    ax.set_ylabel(FIELDS[field])
    ax.grid(True, alpha=0.3)
    ax.legend(title="● feasible ○ not", fontsize="small")
    ax.set_title(title or f"{FIELDS[field]} against {k}")
    return fig


def samples_figure(runs: Mapping, output: str = "y_d", names=None, title=None) -> Figure:
    """Histograms of Monte Carlo samples of ``output``: ``runs`` maps a label (e.g.
    "floor only", "floor + servo gain") to an ``uncertainty.Estimate`` (e.g. of
    ``monte_carlo``); one panel per design."""
    first = next(iter(runs.values()))
    n_designs = np.asarray(getattr(first.values, output)).shape[0]
    names = list(names) if names is not None else [f"design {i}" for i in range(n_designs)]
    fig = _figure(4.6 * n_designs, 3.8)
    axes = np.atleast_1d(fig.subplots(1, n_designs))
    for i, ax in enumerate(axes):
        for label, mc in runs.items():
            v = np.asarray(getattr(mc.values, output), float)[i]
            sd = float(getattr(mc.std, output)[i])
            ax.hist(v, bins=max(5, int(np.sqrt(len(v)))), alpha=0.5, label=f"{label} (σ {sd:.1f})")
        ax.set_xlabel(f"{LABELS[output]} [{UNITS[output]}]")
        ax.set_ylabel("samples")
        ax.set_title(names[i])
        ax.legend(fontsize="x-small")
    fig.suptitle(title or f"Monte Carlo samples of {LABELS[output]}")
    return fig


def frames_figure(images, rate: float, n: int = 6, title: str | None = None) -> Figure:
    """``n`` evenly spaced video frames (``video.frames``) side by side, with their times."""
    idx = np.linspace(0, len(images) - 1, min(n, len(images))).round().astype(int)
    h, w = np.asarray(images[0]).shape[:2]
    fig = _figure(2.2 * len(idx), 2.2 * h / w + 0.5)
    axes = np.atleast_1d(fig.subplots(1, len(idx)))
    for ax, i in zip(axes, idx, strict=True):
        ax.imshow(images[i])
        ax.set_title(f"t = {i / rate:.2f} s", fontsize="small")
        ax.set_axis_off()
    if title:
        fig.suptitle(title)
    return fig


# ------------------------------------- FOSM's linear estimate against a sweep

SWEEP_OUTPUTS = ("y_d", "x_d", "r_d")  #: the panels of ``parameter_sweep_figure``
SWEEPS_JSON = "sweeps.json"  #: the data file of ``write_sweep_figures``


def _floats(v) -> np.ndarray:
    return np.array([math.nan if x is None else x for x in v], float)


def _sigma_ticks(k: float) -> list:
    marks = sorted({1.0, 3.0, float(k)})
    return [-m for m in reversed(marks)] + [0.0] + marks


def _sigma_label(m: float) -> str:
    return "μ" if m == 0 else f"{m:+g}σ".replace("-", "−")


def parameter_sweep_figure(data: Mapping, title: str | None = None) -> Figure:
    """Y_d, X_d and R_d against the swept parameter (``study.parameter_sweep`` data), one line
    per design, with FOSM's linear estimate drawn over the samples.

    Per design: the sampled outputs (● feasible, ○ infeasible, ▽ fallen), the
    tangent μ + J (u − u0) at the mean (dashed, ◆ = μ), and the band μ ± kσ_FOSM
    over u0 ± kσ (shaded, σ_FOSM = |J| σ).  Green: the feasible band
    (|X_d| ≤ 30 mm, |R_d| ≤ 5°); grey lines and the top axis: u0 ± 1σ and ± 3σ.
    """
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    x = np.asarray(data["values"], float)
    u0, s, k = float(data["mean"]), float(data["sigma"]), float(data["k"])
    steps = int(data["n_output_steps"])
    lim = data["limits"]
    fig = _figure(15, 5.4)
    axes = fig.subplots(1, len(SWEEP_OUTPUTS), sharex=True)
    unit = data.get("unit", "1")
    xlabel = f"{data['parameter']} [{'-' if unit == '1' else unit}]"
    for ax, key in zip(axes, SWEEP_OUTPUTS, strict=True):
        if key in lim:
            ax.axhspan(-lim[key], lim[key], color="tab:green", alpha=0.12, lw=0, zorder=0)
            for y in (-lim[key], lim[key]):
                ax.axhline(y, color="tab:green", lw=1.0, alpha=0.7, zorder=1)
        for m in _sigma_ticks(k):
            ax.axvline(u0 + m * s, color="0.35" if m == 0 else "0.6", lw=0.8,
                       ls="-" if m == 0 else (":" if abs(m) == 1 else "--"), zorder=1)  # fmt: skip
        notes = []
        for j, (name, row) in enumerate(data["designs"].items()):
            c = f"C{j}"
            v = _floats(row["outputs"][key])
            ok = np.asarray(row["feasible"], bool)
            fallen = np.asarray(row["n_s"], int) < steps
            ax.plot(x, v, "-", color=c, lw=1.5, zorder=3)
            ax.plot(x[ok], v[ok], "o", color=c, ms=4.5, zorder=4)
            bad = ~ok & ~fallen
            ax.plot(x[bad], v[bad], "o", mfc="white", color=c, ms=5, zorder=4)
            ax.plot(x[fallen], v[fallen], "v", mfc="white", color=c, ms=6.5, zorder=4)
            fo = row.get("fosm")
            lo, hi = np.nanmin(v), np.nanmax(v)
            text = f"{name}: samples {lo:.1f} to {hi:.1f}"
            if fo is not None and fo["std"].get(key) is not None:
                mu, jac, sd = fo["mean"][key], fo["jacobian"][key], fo["std"][key]
                ax.plot(x, mu + jac * (x - u0), "--", color=c, lw=1.2, zorder=3)
                ax.fill_between([u0 - k * s, u0 + k * s], mu - k * sd, mu + k * sd,
                                color=c, alpha=0.10, lw=0, zorder=2)  # fmt: skip
                ax.hlines([mu - k * sd, mu + k * sd], u0 - k * s, u0 + k * s, colors=c,
                          lw=0.9, ls="-.", zorder=2)  # fmt: skip
                ax.plot([u0], [mu], "D", color=c, mec="k", mew=0.7, ms=6.5, zorder=5)
                text += f"; FOSM μ ± {k:g}σ {mu - k * sd:.1f} to {mu + k * sd:.1f}"
            elif fo is not None:
                text += "; falls at the mean: no FOSM"
            notes.append(text)
        ax.set_title("\n".join(notes), loc="left", fontsize="x-small")
        ax.set_xlabel(xlabel)
        ax.set_ylabel(f"{LABELS[key]} [{UNITS[key]}]")
        ax.set_xlim(x.min() - 0.03 * np.ptp(x), x.max() + 0.03 * np.ptp(x))
        ax.grid(True, alpha=0.3)
        top = ax.secondary_xaxis("top", functions=(lambda u: (u - u0) / s, lambda z: u0 + z * s))
        ticks = _sigma_ticks(k)
        top.set_xticks(ticks, [_sigma_label(m) for m in ticks],
                       fontsize="small")  # fmt: skip
    handles = [Line2D([], [], color=f"C{j}", lw=1.5, label=name)
               for j, name in enumerate(data["designs"])]  # fmt: skip
    handles += [
        Line2D([], [], ls="none", marker="o", color="0.3", label="sample: feasible"),
        Line2D([], [], ls="none", marker="o", mfc="white", color="0.3", label="infeasible"),
        Line2D([], [], ls="none", marker="v", mfc="white", color="0.3", label="fallen"),
    ]
    if data.get("fosm"):
        handles += [
            Line2D([], [], ls="--", color="0.3", marker="D", mec="k", label="FOSM: μ + J (u − u0)"),
            Patch(fc="0.3", alpha=0.25, ec="0.3", ls="-.", label=f"FOSM: μ ± {k:g}σ_FOSM"),
        ]
    handles.append(Patch(fc="tab:green", alpha=0.25, label="feasible band"))
    fig.legend(handles=handles, loc="outside lower center", ncol=len(handles), fontsize="small")
    what = f"{data['parameter']} {u0:g} ± {k:g}·{s:g}"
    sub = (f"sampled at {len(x)} points ({steps} steps) against FOSM's linear estimate at the "
           "mean" if data.get("fosm") else data.get("fosm_note") or "")  # fmt: skip
    fig.suptitle(title or f"Y_d, X_d, R_d against {what}: {sub}")
    return fig


def write_sweep_figures(sweeps: Mapping, out_dir: str) -> list[str]:
    """Draw a sweeps document (``study.parameter_sweeps``: ``{"kind": "sweeps", "mean",
    "sigma", "k", "sweeps": {parameter: data}}``) and write ``sweep_<parameter>.png``
    (``parameter_sweep_figure``) per parameter and the document as ``sweeps.json`` into
    ``out_dir``, each atomically.  Returns the paths written (the PNGs, then the JSON).
    ``study.write_sweep_figures`` simulates named designs and calls this."""
    if not isinstance(sweeps, Mapping) or sweeps.get("kind") != "sweeps":
        raise ValueError(
            "write_sweep_figures draws a sweeps document (study.parameter_sweeps); "
            "to simulate designs call study.write_sweep_figures"
        )
    os.makedirs(out_dir, exist_ok=True)
    written = [save_figure(parameter_sweep_figure(data), os.path.join(out_dir, f"sweep_{name}.png"))
               for name, data in sweeps["sweeps"].items()]  # fmt: skip
    path = os.path.join(out_dir, SWEEPS_JSON)
    results.write_json_atomic(path, sweeps)
    return [*written, path]


def sensitivity_figure(doc: Mapping, title: str | None = None) -> Figure:
    """Bars of the Sobol first-order (S1) and total (ST) indices per factor, one panel per
    output, from a ``gsa.analyse`` document (``python -m mjx_gait.sensitivity``)."""
    s = doc["sobol"]
    names, outs = list(s["names"]), list(s["outputs"])
    fig = _figure(width=3.2 * len(outs), height=3.6)
    axes = fig.subplots(1, len(outs), sharey=True)
    x = np.arange(len(names))
    for j, (ax, out) in enumerate(zip(np.atleast_1d(axes), outs, strict=True)):
        ax.bar(x - 0.2, s["S1"][j], 0.4, yerr=s["S1_conf"][j], label="S1 (first order)")
        ax.bar(x + 0.2, s["ST"][j], 0.4, yerr=s["ST_conf"][j], label="ST (total)")
        ax.set_xticks(x)
        ax.set_xticklabels(names, rotation=60, ha="right", fontsize=8)
        ax.set_title(LABELS.get(out, out) if out in LABELS else out, fontsize=9)
        ax.set_ylim(0, 1.05)
    np.atleast_1d(axes)[0].set_ylabel("Sobol index")
    np.atleast_1d(axes)[0].legend(fontsize=7)
    name = doc.get("error_model", {}).get("name", "")
    fig.suptitle(title or f"Which error matters: Sobol indices under {name}", fontsize=10)
    return fig
