"""One-parameter sweeps against FOSM's linear estimate (``study.parameter_sweep`` computes,
``plots.parameter_sweep_figure`` draws): an analytic stand-in for the exact numbers, a short
MJX evaluator and the C engine for the real machinery."""

import json
import os

import jax.numpy as jnp
import numpy as np
import pytest
from matplotlib.figure import Figure

import mjx_gait as mg
from mjx_gait import plots, study
from mjx_gait.rollout import FLOOR, Outcome

DESIGNS = {"deterministic": mg.PRESETS["mjx-sa0"], "robust": mg.PRESETS["mjx-ro0"]}
SHORT = 60  #: 1.2 s rollouts (ev64_short's): the machinery, not the gait
N = 7


class Counting:
    """An evaluator that records the shapes of every call, and counts the flat batches
    run from outside (``values_and_jacobians``: the Jacobians); nothing else changes."""

    def __init__(self, ev):
        self._ev = ev
        self.calls = []
        self.jacobian_calls = 0

    def __call__(self, designs, env):
        self.calls.append((np.shape(designs), np.shape(env)))
        return self._ev(designs, env)

    def run_flat(self, fn_map, *args):
        self.jacobian_calls += 1
        return self._ev.run_flat(fn_map, *args)

    def __getattr__(self, name):
        return getattr(self._ev, name)


def _toy(design, u):
    """Y_d = 1e4 (f − 0.1)² + 30 r + a_1: a minimum at f = 0.1 (FOSM sees slope 0);
    X_d = 3000 (f − 0.1) + 100 r; R_d = 200 |f − 0.1| + 1 (a V); falls for f < 0.08."""
    f, r = u[0], u[1]
    return Outcome(
        y_d=1e4 * (f - 0.1) ** 2 + 30.0 * r + design[0, 0],
        x_d=3000.0 * (f - 0.1) + 100.0 * r,
        r_d=200.0 * jnp.abs(f - 0.1) + 1.0,
        z_h=210.0 + 0.0 * f,
        n_s=jnp.where(f < 0.08 - 1e-6, 100, 240).astype(jnp.int32),
    )


@pytest.fixture(scope="module")
def toy():
    return mg.Evaluator.from_rollout(_toy, params=FLOOR)


@pytest.fixture(scope="module")
def short(ev64_short):
    """The float64 MJX evaluator over 1.2 s that other files share: its values program at
    2 × N = 14 rows (test_evaluator's grids compile it too) and its one-design Jacobian
    program (test_uncertainty's ``fosm_short``) serve every MJX test here."""
    assert ev64_short.n_output_steps == SHORT
    return ev64_short


def _line(ax, x, y):
    """The line of ``ax`` with exactly these data, or None."""
    for ln in ax.lines:
        xd, yd = np.asarray(ln.get_xdata(), float), np.asarray(ln.get_ydata(), float)
        if xd.shape == np.shape(x) and np.allclose(xd, x) and np.allclose(yd, y, atol=1e-6):
            return ln
    return None


def test_toy_sweep_numbers_and_fosm_entries(toy):
    ev = Counting(toy)
    a1 = DESIGNS["deterministic"][0, 0]
    data = study.parameter_sweep(DESIGNS, 0, (0.1, 0.1), (0.01, 0.02), n=N, evaluator=ev)
    assert ev.calls == [((2, 4, 5), (1, N, 2))]  # every design × point, one call
    # one Jacobian call per design: the one-design program the robust validation compiles
    assert ev.jacobian_calls == len(DESIGNS)
    x = np.asarray(data["values"])
    np.testing.assert_allclose(x, np.linspace(0.07, 0.13, N))
    assert x[N // 2] == 0.1 and data["parameter"] == "friction" and data["unit"] == "1"
    assert (data["mean"], data["sigma"], data["k"], data["fosm"]) == (0.1, 0.01, 3.0, True)
    row = data["designs"]["deterministic"]
    assert set(row["outputs"]) == {"y_d", "x_d", "r_d", "z_h"}
    y = np.asarray(row["outputs"]["y_d"])
    np.testing.assert_allclose(y, 1e4 * (x - 0.1) ** 2 + 3.0 + a1, rtol=1e-5)
    np.testing.assert_allclose(row["outputs"]["r_d"], 200 * np.abs(x - 0.1) + 1, atol=1e-4)
    assert row["n_s"] == [100] + [240] * (N - 1)
    # feasible: standing, |X_d| ≤ 30 (X_d = 3000 (f − 0.1) + 10) and |R_d| ≤ 5
    xd = 3000 * (x - 0.1) + 10
    want = (np.abs(xd) <= 30) & (200 * np.abs(x - 0.1) + 1 <= 5) & (x >= 0.08 - 1e-9)
    assert row["feasible"] == want.tolist() and sum(want) == 2  # f = 0.09 and 0.1
    fo = row["fosm"]
    assert fo["n_s"] == 240 and fo["fallen"] is False
    np.testing.assert_allclose([fo["jacobian"][k] for k in ("y_d", "x_d", "z_h")], [0, 3000, 0],
                               atol=1e-3)  # fmt: skip
    assert abs(fo["jacobian"]["r_d"]) == pytest.approx(200, rel=1e-5)  # one side of the V
    assert fo["std"]["x_d"] == pytest.approx(30.0, rel=1e-5)  # |J| σ_friction alone
    assert fo["mean"]["y_d"] == pytest.approx(y[N // 2], abs=1e-4)
    # restitution: its own column of the Jacobian, σ_restitution, friction held at the mean
    rest = study.parameter_sweep(DESIGNS, 1, (0.1, 0.1), (0.01, 0.02), n=N, evaluator=toy)
    fo = rest["designs"]["robust"]["fosm"]
    assert rest["parameter"] == "restitution" and rest["sigma"] == 0.02
    np.testing.assert_allclose([fo["jacobian"]["y_d"], fo["jacobian"]["x_d"]], [30, 100],
                               rtol=1e-5)  # fmt: skip
    assert fo["std"]["x_d"] == pytest.approx(2.0, rel=1e-5)
    assert np.ptp(rest["designs"]["robust"]["outputs"]["r_d"]) == pytest.approx(0, abs=1e-5)
    json.dumps(data, allow_nan=False)  # JSON-ready as it is


def test_toy_sweep_holds_the_other_parameter_at_the_mean_and_marks_a_fall(toy):
    data = study.parameter_sweep(DESIGNS["robust"], 0, (0.1, 0.25), 0.01, n=5, evaluator=toy)
    row = data["designs"]["design"]
    x = np.asarray(data["values"])
    np.testing.assert_allclose(row["outputs"]["x_d"], 3000 * (x - 0.1) + 25.0, atol=1e-3)
    assert data["u0"] == [0.1, 0.25]
    fell = study.parameter_sweep(DESIGNS["robust"], 0, (0.07, 0.1), 0.005, n=5, evaluator=toy)
    fo = fell["designs"]["design"]["fosm"]
    assert fo["fallen"] is True and fo["n_s"] == 100
    assert all(v is None for v in fo["std"].values())  # inf → null: no FOSM band
    plots.parameter_sweep_figure(fell)  # draws without a band
    ev = Counting(toy)  # a bad argument fails before any rollout or Jacobian
    with pytest.raises(ValueError, match="friction must be finite and > 0"):
        study.parameter_sweep(DESIGNS, 0, (0.02, 0.1), 0.01, evaluator=ev)
    with pytest.raises(ValueError, match="index must be 0..1"):
        study.parameter_sweep(DESIGNS, 2, evaluator=ev)
    with pytest.raises(ValueError, match="n must be"):
        study.parameter_sweep(DESIGNS, 0, n=1, evaluator=ev)
    with pytest.raises(ValueError, match="sigma must be >= 0"):
        study.parameter_sweep(DESIGNS, 0, sigma=(0.01, -0.01), evaluator=ev)
    with pytest.raises(ValueError, match="sigma must be > 0"):  # a sweep needs a width
        study.parameter_sweep(DESIGNS, 0, sigma=(0.01, 0.0), evaluator=ev)
    with pytest.raises(ValueError, match="mean must have 2 entries"):
        study.parameter_sweeps(DESIGNS, (0.1, 0.1, 0.1), evaluator=ev)
    with pytest.raises(ValueError, match="restitution"):  # the second sweep's range
        study.write_sweep_figures(DESIGNS, "unused", (0.1, 0.02), 0.01, evaluator=ev)
    assert ev.calls == [] and ev.jacobian_calls == 0


def test_plots_draws_a_sweeps_document_and_refuses_designs(toy, tmp_path):
    """``plots.write_sweep_figures`` writes what ``study.parameter_sweeps`` computed, with no
    evaluator of its own; given designs it says where the simulating version is."""
    ev = Counting(toy)
    doc = study.parameter_sweeps(DESIGNS, (0.1, 0.1), (0.01, 0.02), evaluator=ev, n=5)
    assert ev.calls == [((2, 4, 5), (1, 5, 2))] * 2 and ev.jacobian_calls == len(DESIGNS)
    assert doc["kind"] == "sweeps" and list(doc["sweeps"]) == ["friction", "restitution"]
    assert doc["sweeps"]["restitution"]["sigma"] == 0.02
    paths = plots.write_sweep_figures(doc, str(tmp_path / "s"))
    assert [os.path.basename(p) for p in paths] == [
        "sweep_friction.png", "sweep_restitution.png", "sweeps.json"]  # fmt: skip
    with open(paths[2]) as f:
        assert json.load(f) == json.loads(json.dumps(doc))
    with pytest.raises(ValueError, match="study.write_sweep_figures"):
        plots.write_sweep_figures(DESIGNS, str(tmp_path / "t"))
    assert len(ev.calls) == 2  # drawing ran nothing


def test_toy_figure_draws_samples_tangent_band_and_limits(toy):
    data = study.parameter_sweep(DESIGNS, 0, n=N, evaluator=toy)
    fig = plots.parameter_sweep_figure(data, title="t")
    assert isinstance(fig, Figure) and len(fig.axes) == 3
    assert [ax.get_ylabel() for ax in fig.axes] == ["Y_d [mm]", "X_d [mm]", "R_d [deg]"]
    assert all(ax.get_xlabel() == "friction [-]" for ax in fig.axes)
    x = np.asarray(data["values"])
    for name, row in data["designs"].items():
        fo = row["fosm"]
        for ax, k in zip(fig.axes, plots.SWEEP_OUTPUTS, strict=True):
            v = np.asarray(row["outputs"][k])
            assert _line(ax, x, v) is not None, (name, k)  # the sampled curve
            tangent = fo["mean"][k] + fo["jacobian"][k] * (x - 0.1)
            assert _line(ax, x, tangent) is not None, (name, k)  # FOSM's line
    # hollow markers: exactly the infeasible (○) and fallen (▽) samples
    ax = fig.axes[1]
    n_bad = sum(not ok for row in data["designs"].values() for ok in row["feasible"])
    hollow = sum(
        len(ln.get_xdata())
        for ln in ax.lines
        if ln.get_marker() in ("o", "v") and ln.get_markerfacecolor() == "white"
    )
    assert hollow == n_bad > 0
    # the feasible band: ±30 mm on X_d, ±5° on R_d, none on Y_d
    assert [len(a.patches) for a in fig.axes] == [0, 1, 1]
    for ax, lim in ((fig.axes[1], 30.0), (fig.axes[2], 5.0)):
        verts = ax.patches[0].get_transform().transform(ax.patches[0].get_path().vertices)
        ys = ax.transData.inverted().transform(verts)[:, 1]
        assert (ys.min(), ys.max()) == pytest.approx((-lim, lim))
    # FOSM's ±3σ band, μ ± 3|J|σ: a friction-wide fill per design and panel
    fo = data["designs"]["deterministic"]["fosm"]
    band = fig.axes[1].collections[0].get_paths()[0].vertices
    assert band[:, 1].min() == pytest.approx(fo["mean"]["x_d"] - 3 * fo["std"]["x_d"], abs=1e-3)
    assert band[:, 0].min() == pytest.approx(0.07) and band[:, 0].max() == pytest.approx(0.13)
    assert fig._suptitle.get_text() == "t"


def test_c_engine_gives_the_samples_without_a_fosm_line(tmp_path):
    ev = mg.make_evaluator(engine="c", n_output_steps=SHORT, nthread=2)
    data = study.parameter_sweep(DESIGNS, 1, n=5, evaluator=ev)
    assert data["fosm"] is False and data["engine"] == "c" and "values only" in data["fosm_note"]
    assert all(row["fosm"] is None for row in data["designs"].values())
    assert len(data["designs"]["robust"]["outputs"]["y_d"]) == 5
    fig = plots.parameter_sweep_figure(data)
    assert "values only" in fig._suptitle.get_text()
    assert not any(ln.get_linestyle() == "--" and len(ln.get_xdata()) == 5
                   for ax in fig.axes for ln in ax.lines)  # no tangent  # fmt: skip


@pytest.mark.x64
def test_c_samples_with_the_mjx_tangent(short):
    """``jacobians=``: the samples in C MuJoCo, the FOSM line from MJX's Jacobians; at the
    mean the tangent's value is MJX's, the sample there C's: they agree within the
    MJX-vs-C tolerance (tests/test_evaluator.py: 2 mm over 4.8 s)."""
    ev = mg.make_evaluator(engine="c", n_output_steps=SHORT, nthread=2)
    data = study.parameter_sweep(DESIGNS, 0, n=N, evaluator=ev, jacobians=short)
    assert data["engine"] == "c" and data["fosm"] is True and data["fosm_engine"] == "jax"
    for row in data["designs"].values():
        assert row["fosm"]["mean"]["y_d"] == pytest.approx(row["outputs"]["y_d"][N // 2], abs=2.0)
        assert abs(row["fosm"]["jacobian"]["y_d"]) > 0
    longer = mg.make_evaluator(engine="c", n_output_steps=SHORT + 1, nthread=1)
    with pytest.raises(ValueError, match="parameters and horizon"):
        study.parameter_sweep(DESIGNS, 0, n=N, evaluator=longer, jacobians=short)
    with pytest.raises(ValueError, match="must give Jacobians"):
        study.parameter_sweep(DESIGNS, 0, n=N, evaluator=ev, jacobians=ev)


@pytest.mark.x64
def test_mjx_sweep_one_call_and_the_tangent_touches_the_samples_at_the_mean(short):
    ev = Counting(short)
    data = study.parameter_sweep(DESIGNS, 0, n=N, evaluator=ev)
    assert ev.calls == [((2, 4, 5), (1, N, 2))]
    assert data["n_output_steps"] == SHORT and data["engine"] == "jax" and data["fosm"] is True
    assert list(data["designs"]) == ["deterministic", "robust"]
    for row in data["designs"].values():
        fo = row["fosm"]
        assert fo["n_s"] == SHORT and not fo["fallen"]
        for k in plots.SWEEP_OUTPUTS:
            v = row["outputs"][k]
            assert len(v) == N and len(row["feasible"]) == N and len(row["n_s"]) == N
            # the tangent μ + J (u − u0) at u0 is the sampled value at the mean
            assert fo["mean"][k] == pytest.approx(v[N // 2], abs=1e-3), k
            assert fo["std"][k] == pytest.approx(abs(fo["jacobian"][k]) * 0.01)
        assert np.ptp(row["outputs"]["y_d"]) > 0  # the friction reaches the outputs
    assert data["designs"]["deterministic"]["outputs"] != data["designs"]["robust"]["outputs"]
    fig = plots.parameter_sweep_figure(data)
    assert len(fig.axes) == 3


@pytest.mark.x64
def test_mjx_write_sweep_figures(short, tmp_path):
    ev = Counting(short)
    out = tmp_path / "figs"
    paths = study.write_sweep_figures(DESIGNS, str(out), (0.1, 0.1), (0.01, 0.01), evaluator=ev,
                                      n=N)  # fmt: skip
    assert [os.path.basename(p) for p in paths] == [
        "sweep_friction.png", "sweep_restitution.png", "sweeps.json"]  # fmt: skip
    assert ev.calls == [((2, 4, 5), (1, N, 2))] * 2  # one call per parameter
    assert ev.jacobian_calls == len(DESIGNS)  # at the mean, shared by both parameters
    for p in paths[:2]:
        with open(p, "rb") as f:
            assert f.read(8) == b"\x89PNG\r\n\x1a\n"
    with open(paths[2]) as f:
        doc = json.loads(f.read(), parse_constant=lambda c: pytest.fail(f"non-JSON {c}"))
    assert doc["kind"] == "sweeps" and doc["mean"] == [0.1, 0.1] and doc["sigma"] == [0.01, 0.01]
    assert list(doc["sweeps"]) == ["friction", "restitution"]
    assert [doc["sweeps"][k]["index"] for k in doc["sweeps"]] == [0, 1]
    r = doc["sweeps"]["restitution"]["designs"]["robust"]
    assert r["design"] == np.round(DESIGNS["robust"], 6).tolist()
    assert len(r["outputs"]["x_d"]) == N and r["fosm"]["jacobian"]["x_d"] is not None
    assert not list(out.glob(".tmp-*"))
