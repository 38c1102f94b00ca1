"""The paper's figures (Figs. 5–17) from designs and results documents.

Every ``*_figure`` function takes plain data (designs as (4, 5) arrays [deg],
results dicts as written by ``python -m mjx_gait.sa`` / ``.robust``) and returns
a ``matplotlib.figure.Figure``.  They use matplotlib's object API, never
``pyplot``, so they need no GUI and never touch the user's backend; in a
notebook a returned figure is shown inline.  ``write_figures(doc, out_dir)``
writes all figures of a results document as PNGs, each atomically:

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

``write_sweep_figures(designs, out_dir, mean, sigma)`` simulates named designs
on one-parameter sweeps over mean ± 3σ and writes (each atomically):

=======================  ===================================================
file                     content
=======================  ===================================================
sweep_friction.png       Y_d, X_d, R_d against friction over μ ± 3σ, with
                         FOSM's tangent line and its ±3σ band drawn over the
                         samples: where the linear estimate fails
sweep_restitution.png    ... against restitution
sweeps.json              the data of both (``parameter_sweep``)
=======================  ===================================================

(one ``sweep_<parameter>.png`` per uncertain parameter of the evaluator).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping

import numpy as np
from matplotlib.figure import Figure

from mjx_gait import gait

UNITS = {"y_d": "mm", "x_d": "mm", "r_d": "deg", "z_h": "mm"}
LABELS = {"y_d": "Y_d", "x_d": "X_d", "r_d": "R_d", "z_h": "Z_h"}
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


def _designs(designs) -> dict:
    if isinstance(designs, Mapping):
        return {str(k): np.asarray(v, float) for k, v in designs.items()}
    d = np.asarray(designs, float)
    if d.shape == (4, 5):
        return {"design": d}
    return {f"design {i}": x for i, x in enumerate(d)}


# ------------------------------------------------------------------ Fig. 5


def com_trajectories(designs, env=(0.1, 0.1), *, evaluator=None, model=None) -> np.ndarray:
    """Centre-of-mass trajectories (N, 240, 3) [mm] of designs (N, 4, 5) on one floor,
    by the MJX evaluator with ``trajectory=True`` (the same rollout as the numbers).

    ``evaluator``: an ``Evaluator`` built with ``trajectory=True`` (reuse it: it is one
    compile); default: one is built for ``model`` (default the bundled robot).
    """
    from mjx_gait.evaluator import make_evaluator

    ev = evaluator if evaluator is not None else make_evaluator(model, trajectory=True)
    if not ev.trajectory:
        raise ValueError("com_trajectories needs an evaluator built with trajectory=True")
    out = ev(np.asarray(designs, float), np.asarray(env, float))
    return np.asarray(out.com, float)


def com_figure(trajectories: Mapping, title: str | None = None) -> Figure:
    """Fig. 5: the centre of mass seen from above, one line per named trajectory
    ((T, 3) [mm] each, e.g. ``Outcome.com``); X sideways (robot's right), Y forward."""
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
    _gait_axes(ax, _designs(designs), i)
    joints = ("hip and ankle roll", "hip pitch", "knee", "ankle pitch")[i - 1]
    ax.set_title(title or f"A cycle of gait function GF_{i}(t) ({joints})")
    return fig


def gait_functions_figure(designs, title: str | None = None) -> Figure:
    """All four gait functions of each named design in a 2 × 2 grid."""
    fig = _figure(10, 6.5)
    axes = fig.subplots(2, 2)
    designs = _designs(designs)
    for i, ax in enumerate(axes.ravel(), start=1):
        _gait_axes(ax, designs, i, legend=i == 1)
    fig.suptitle(title or "One cycle of each gait function (Eq. 1) and its key poses")
    return fig


# ---------------------------------------------------------------- Figs. 10-12


def history_figure(history: list, output: str = "y_d", k: float = 3.0, title=None) -> Figure:
    """Figs. 10–12: μ ± kσ of ``output`` (y_d, x_d or r_d) at every new best robust
    feasible design of a robust run's history (``results["robust"]["history"]``)."""
    if output not in UNITS:
        raise ValueError(f"output must be one of {', '.join(UNITS)}, got {output!r}")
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
    designs = _designs(designs)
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
    outputs = list(UNITS)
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
    from mjx_gait import results as res

    # write_atomic gives the file 0666 & ~umask: a figure to share
    res.write_atomic(path, lambda f: fig.savefig(f, format="png", dpi=dpi), binary=True)
    return path


def figures(doc: Mapping, com: Mapping | None = None) -> dict:
    """All figures of a results document: file name → Figure (see module docstring).

    ``com``: name → (T, 3) centre-of-mass trajectory [mm] for Fig. 5 (e.g. from
    ``com_trajectories``); without it Fig. 5 is left out.
    """
    return {name: make() for name, make in _figure_makers(doc, com).items()}


def _floor(doc: Mapping) -> tuple:
    cfg = doc.get("config", {})
    if "mean" in cfg:
        return tuple(float(v) for v in cfg["mean"])
    return float(cfg.get("friction", 0.1)), float(cfg.get("restitution", 0.1))


def compared_designs(doc: Mapping) -> dict:
    """The designs a results document's figures compare: ``start`` and ``best``
    (SA), or ``deterministic`` and ``robust`` (robust run; ``robust`` only when its
    stage found a feasible design)."""
    if doc.get("kind") == "robust":
        out = {"deterministic": doc["deterministic"]["best"]["design"]}
        rob = doc.get("robust")
        if rob and rob["best"]["feasible"]:
            out["robust"] = rob["best"]["design"]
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
    if "robust" in designs:
        for i in range(1, 5):
            makers[f"fig{12 + i:02d}_gf{i}.png"] = lambda i=i: gait_function_figure(designs, i)
        makers["fig17_knee_ankle.png"] = lambda: joints_figure(designs)
    if robust and doc.get("validation"):
        makers["fosm_vs_mc.png"] = lambda: validation_figure(doc["validation"])
    return makers


def write_figures(
    doc: Mapping, out_dir: str, *, com: Mapping | None = None, evaluator=None, model=None,
    com_figure_: bool = True,
) -> tuple[list, list]:  # fmt: skip
    """Write every figure of a results document into ``out_dir`` as PNG (atomically).

    Fig. 5 needs the centre-of-mass trajectories: pass ``com`` (name → (T, 3) mm),
    or an ``evaluator`` built with ``trajectory=True`` (or a ``model`` to build one
    for) and they are simulated at the run's nominal floor; ``com_figure_=False``
    leaves Fig. 5 out.

    One figure failing does not stop the others.  Returns (paths written,
    one-line error messages).
    """
    os.makedirs(out_dir, exist_ok=True)
    errors = []
    if com is None and com_figure_:
        try:
            designs = compared_designs(doc)
            trajs = com_trajectories(
                np.stack(list(designs.values())), _floor(doc), evaluator=evaluator, model=model
            )
            com = dict(zip(designs, trajs, strict=True))
        except Exception as exc:  # noqa: BLE001 - a figure never stops a run
            errors.append(f"fig05_com.png: {type(exc).__name__}: {exc}")
    written = []
    for name, make in _figure_makers(doc, com).items():
        try:
            fig = make()
            written.append(save_figure(fig, os.path.join(out_dir, name)))
        except Exception as exc:  # noqa: BLE001
            errors.append(f"{name}: {type(exc).__name__}: {exc}")
    return written, errors


# ------------------------------------------------- studies (notebooks 01, 04)

FIELDS = {**{k: f"{LABELS[k]} [{UNITS[k]}]" for k in UNITS}, "n_s": "N_s [0.02 s steps]",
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
    "floor only", "floor + servo gain") to a ``uncertainty.MonteCarlo``; one panel
    per design."""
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
_ALL_OUTPUTS = ("y_d", "x_d", "r_d", "z_h")


def _engine(ev) -> str:
    return getattr(ev, "engine", "jax")


def _sweep_evaluator(evaluator):
    if evaluator is not None:
        return evaluator
    from mjx_gait import uncertainty

    return uncertainty.default_evaluator()  # float32, cached: the one ``fosm`` uses


def _param_vector(v, n: int, what: str, positive: bool = False) -> np.ndarray:
    a = np.asarray(v, float).reshape(-1)
    if a.size == 1 and n > 1:
        a = np.repeat(a, n)
    if a.shape != (n,) or not np.all(np.isfinite(a)) or (positive and np.any(a <= 0)):
        need = "> 0" if positive else "finite"
        raise ValueError(f"{what} must be {n} {need} numbers (one per parameter), got {v!r}")
    return a


def _sweep_values(ev, index: int, u, s, k: float, n: int) -> np.ndarray:
    """The n points of parameter ``index`` over u ± kσ (checked: cheap, before any rollout)."""
    if not 0 <= index < ev.n_params:
        raise ValueError(f"index must be 0..{ev.n_params - 1}, got {index}")
    if int(n) != n or n < 2:
        raise ValueError(f"n must be a whole number >= 2, got {n}")
    n = int(n)
    if not (math.isfinite(k) and k > 0):
        raise ValueError(f"k must be > 0, got {k}")
    x = np.linspace(u[index] - k * s[index], u[index] + k * s[index], n)
    if n % 2:
        x[n // 2] = u[index]  # the mean itself is a sample: the tangent's point of contact
    p = ev.params[index]
    if p.check is not None:
        p.check(x)  # one line, e.g. "friction must be finite and > 0, got -0.02"
    return x


def _fosm_at_mean(designs, u, ev):
    """(Outcome (B,), Jacobian (B, 4, n)) at ``u`` by ``jax.jacfwd``; None off engine "jax"."""
    if _engine(ev) != "jax":
        return None
    import jax

    from mjx_gait import uncertainty

    # one design a call: the program the robust command's validation has compiled already
    parts = [uncertainty.values_and_jacobians(designs[i : i + 1], u, evaluator=ev)
             for i in range(len(designs))]  # fmt: skip
    out = jax.tree_util.tree_map(lambda *a: np.concatenate(a), *[p[0] for p in parts])
    return out, np.concatenate([p[1] for p in parts])


def _sweep(names, d, index, u, s, k, n, ev, lin) -> dict:
    """One ``parameter_sweep`` document from validated inputs; ``lin`` from ``_fosm_at_mean``."""
    from mjx_gait import study
    from mjx_gait.objective import R_LIMIT_DEG as R_LIMIT
    from mjx_gait.objective import X_LIMIT_MM as X_LIMIT
    from mjx_gait.objective import Z_MIN_MM as Z_MIN
    from mjx_gait.results import design_list, finite_json

    x = _sweep_values(ev, index, u, s, k, n)
    p = ev.params[index]
    axes = {p.name: x}
    # study.sweep holds the parameters off its grid at their nominal: one held elsewhere
    # (a mean other than the nominal) goes on the grid as a one-value axis
    moved = [i for i in range(ev.n_params) if i != index and u[i] != ev.nominal[i]]
    if len(moved) > 1:
        raise ValueError(
            "a sweep holds at most one other parameter away from its nominal value, got "
            + ", ".join(ev.params[i].name for i in moved)
        )
    axes.update({ev.params[i].name: [u[i]] for i in moved})
    grid = study.sweep(d, axes, evaluator=ev)  # every design × every point: one call
    b = d.shape[0]
    vals = {key: np.asarray(getattr(grid.outcome, key), float).reshape(b, -1) for key in
            (*_ALL_OUTPUTS, "n_s")}  # fmt: skip
    ok = np.asarray(grid.feasible, bool).reshape(b, -1)
    steps = int(ev.n_output_steps)
    engine = _engine(ev)
    note = None if lin is not None else (
        f"engine {engine!r} gives values only: no FOSM line (needs jax.jacfwd, engine 'jax')"
    )  # fmt: skip
    rows = {}
    for i, name in enumerate(names):
        row = {
            "design": design_list(d[i]),
            "outputs": {key: vals[key][i].tolist() for key in _ALL_OUTPUTS},
            "n_s": vals["n_s"][i].astype(int).tolist(),
            "feasible": ok[i].tolist(),
            "fosm": None,
        }
        if lin is not None:
            out, jac = lin
            n_s0 = int(np.asarray(out.n_s)[i])
            fallen = n_s0 < steps
            mu = {key: float(np.asarray(getattr(out, key))[i]) for key in _ALL_OUTPUTS}
            dj = {key: float(jac[i, j, index]) for j, key in enumerate(_ALL_OUTPUTS)}
            # σ_FOSM of this parameter alone (Eq. 36 with one term); a fall at the mean: inf
            sd = {key: math.inf if fallen else abs(dj[key]) * float(s[index]) for key in dj}
            row["fosm"] = {"mean": mu, "jacobian": dj, "std": sd, "n_s": n_s0,
                           "fallen": fallen}  # fmt: skip
        rows[name] = row
    doc = {
        "parameter": p.name,
        "index": int(index),
        "unit": p.unit,
        "mean": float(u[index]),
        "sigma": float(s[index]),
        "k": float(k),
        "u0": [float(v) for v in u],
        "params": [q.name for q in ev.params],
        "values": x.tolist(),
        "n_output_steps": steps,
        "engine": engine,
        "fosm": lin is not None,
        "fosm_note": note,
        "limits": {"x_d": X_LIMIT, "r_d": R_LIMIT, "z_h_min": Z_MIN},
        "designs": rows,
    }
    return finite_json(doc)


def parameter_sweep(
    designs, index: int = 0, mean=(0.1, 0.1), sigma=(0.01, 0.01), k: float = 3.0,
    n: int = 25, *, evaluator=None,
) -> dict:  # fmt: skip
    """Outputs of named designs against one uncertain parameter over mean ± kσ, with
    FOSM's linear estimate at the mean: the data of ``parameter_sweep_figure``.

    Every design runs on every one of the ``n`` points in one evaluator call
    (``study.sweep``); the other parameters stay at ``mean``.  The FOSM side (the
    outcome μ and ∂Out/∂u_index at the mean) comes from
    ``uncertainty.values_and_jacobians`` (``jax.jacfwd``), so only for an MJX
    evaluator (engine "jax"); for another engine ``fosm`` is False and
    ``fosm_note`` says why.

    Args:
      designs: named designs ``{name: (4, 5)}`` [deg], or (B, 4, 5) / (4, 5).
      index: which parameter of the evaluator (0 friction, 1 restitution).
      mean, sigma: the parameters' mean U and σ_u (one value per parameter).
      k: half-width of the sweep in σ (default ±3σ); ``n`` points (an odd ``n``
        puts the mean itself on the grid).
      evaluator: default ``uncertainty.default_evaluator()`` (float32, 4.8 s).

    Returns:
      A JSON-ready dict (non-finite numbers as None): ``parameter``, ``unit``,
      ``mean``, ``sigma``, ``k``, ``values`` (n,), ``n_output_steps``, ``engine``,
      ``fosm``, ``fosm_note``, ``limits`` and per design ``designs[name]``:
      ``outputs`` (y_d, x_d, r_d, z_h: (n,) each; mm, deg), ``n_s`` (n,),
      ``feasible`` (n,) bool, and ``fosm``: ``mean`` (μ per output),
      ``jacobian`` (d out / d parameter, output unit per parameter unit),
      ``std`` (σ_FOSM = |J| σ of this parameter alone; None where the design
      falls at the mean), ``n_s`` and ``fallen`` at the mean — or None.
    """
    named = _designs(designs)
    ev = _sweep_evaluator(evaluator)
    u = _param_vector(mean, ev.n_params, "mean")
    s = _param_vector(sigma, ev.n_params, "sigma", positive=True)
    d = np.stack(list(named.values()))
    _sweep_values(ev, int(index), u, s, float(k), n)  # a bad argument fails before the Jacobian
    return _sweep(list(named), d, int(index), u, s, float(k), n, ev, _fosm_at_mean(d, u, ev))


def _floats(v) -> np.ndarray:
    return np.array([math.nan if x is None else x for x in v], float)


def _sigma_ticks(k: float) -> list:
    marks = sorted({1.0, 3.0, float(k)})
    return [-m for m in reversed(marks)] + [0.0] + marks


def _sigma_label(m: float) -> str:
    return "μ" if m == 0 else f"{m:+g}σ".replace("-", "−")


def parameter_sweep_figure(data: Mapping, title: str | None = None) -> Figure:
    """Y_d, X_d and R_d against the swept parameter (``parameter_sweep`` data), one line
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


def write_sweep_figures(
    designs, out_dir: str, mean=(0.1, 0.1), sigma=(0.01, 0.01), *, evaluator=None,
    k: float = 3.0, n: int = 25,
) -> list[str]:  # fmt: skip
    """Sweep named designs over mean ± kσ of each uncertain parameter of the evaluator
    (friction, restitution) and write ``sweep_<parameter>.png`` (``parameter_sweep_figure``)
    and ``sweeps.json`` (``{"mean", "sigma", "sweeps": {parameter: parameter_sweep
    data}}``) into ``out_dir``, each atomically.

    One evaluator call per parameter (all designs × all points) and, for an MJX
    evaluator, one ``values_and_jacobians`` call at the mean for both.  Returns the
    paths written (the PNGs, then the JSON).
    """
    from mjx_gait import results

    named = _designs(designs)
    ev = _sweep_evaluator(evaluator)
    u = _param_vector(mean, ev.n_params, "mean")
    s = _param_vector(sigma, ev.n_params, "sigma", positive=True)
    d = np.stack(list(named.values()))
    for i in range(ev.n_params):  # a bad argument fails before the Jacobian
        _sweep_values(ev, i, u, s, float(k), n)
    lin = _fosm_at_mean(d, u, ev)
    sweeps = {p.name: _sweep(list(named), d, i, u, s, float(k), n, ev, lin)
              for i, p in enumerate(ev.params)}  # fmt: skip
    os.makedirs(out_dir, exist_ok=True)
    written = [save_figure(parameter_sweep_figure(data), os.path.join(out_dir, f"sweep_{name}.png"))
               for name, data in sweeps.items()]  # fmt: skip
    path = os.path.join(out_dir, SWEEPS_JSON)
    results.write_json_atomic(path, {"kind": "sweeps", "mean": u.tolist(), "sigma": s.tolist(),
                                     "k": float(k), "sweeps": sweeps})  # fmt: skip
    return [*written, path]
