"""Figures (``mjx_gait.plots``) from plain data and a small results document; the data
that needs an evaluator comes from ``mjx_gait.study``."""

import json
from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure

import mjx_gait as mg
from mjx_gait import cli, plots

PNG = b"\x89PNG\r\n\x1a\n"


def is_png(path) -> bool:
    with open(path, "rb") as f:
        return f.read(8) == PNG


def robust_doc():
    det, rob = mg.PRESETS["mjx-sa0"], mg.PRESETS["mjx-ro0"]
    row = {"y_d": 30.0, "x_d": 5.0, "r_d": 1.0, "z_h": 215.7, "n_s": 240, "sigma_y_d": 2.0,
           "sigma_x_d": 1.0, "sigma_r_d": 0.5, "sigma_z_h": 0.0}  # fmt: skip

    def out(fs, ms):
        return {"unit": "mm", "fosm_mean": 1.0, "fosm_std": fs, "mc_mean": 1.0, "mc_std": ms,
                "mc_over_fosm_std": None}  # fmt: skip

    v = {
        name: {"outputs": {k: out(fs, 2.0) for k in ("y_d", "x_d", "r_d", "z_h")},
               "feasible_fraction": ff}
        for name, fs, ff in (("deterministic", None, 0.1), ("robust", 1.5, 0.6))
    }  # fmt: skip
    return {
        "kind": "robust",
        "config": {"mean": [0.1, 0.1]},
        "start": {"design": mg.PRESETS["paper-initial"].tolist()},
        "deterministic": {"best": {"design": det.tolist(), "feasible": True}, "history": []},
        "robust": {"best": {"design": rob.tolist(), "feasible": True},
                   "history": [dict(row, iteration=3), dict(row, iteration=9, y_d=40.0)]},
        "validation": {"samples": 4, "designs": v},
    }  # fmt: skip


def test_gait_function_cycle_matches_key_poses():
    d = mg.PRESETS["mjx-sa0"]
    t, g, tk, gk = plots.gait_function_cycle(d, 3)
    assert t[0] == 0.0 and t[-1] == pytest.approx(1.2) and g.shape == t.shape
    np.testing.assert_allclose(tk, [0, 0.3, 0.6, 0.9, 1.2])
    # the right knee's key poses in the second cycle (k = 4..7) are GF_3 at 0, 0.3, 0.6, 0.9 s
    kp = np.asarray(mg.key_poses(d))[4:8, 2]
    np.testing.assert_allclose(gk[:4], kp, atol=1e-6)
    assert gk.min() >= 0.0  # Eq. 10


def test_figures_have_labelled_axes_with_units():
    d = {"a": mg.PRESETS["mjx-sa0"], "b": mg.PRESETS["mjx-ro0"]}
    com = {"a": np.cumsum(np.ones((240, 3)), 0)}
    doc = robust_doc()
    figs = [
        plots.com_figure(com),
        plots.gait_function_figure(d, 2),
        plots.gait_functions_figure(d),
        plots.history_figure(doc["robust"]["history"], "x_d"),
        plots.history_figure([], "y_d"),
        plots.joints_figure(d),
        plots.validation_figure(doc["validation"]),
    ]
    for fig in figs:
        assert isinstance(fig, Figure)
        for ax in fig.axes:
            assert "[" in ax.get_ylabel() and ax.get_ylabel().endswith("]"), ax.get_ylabel()
        assert any(u in " ".join(ax.get_xlabel() + ax.get_ylabel() for ax in fig.axes)
                   for u in ("[mm]", "[deg]", "[s]"))  # fmt: skip
    with pytest.raises(ValueError, match="1..4"):
        plots.gait_function_figure(d, 5)


def test_write_figures_robust_and_sa(tmp_path):
    doc = robust_doc()
    com = {"deterministic": np.zeros((240, 3)), "robust": np.ones((240, 3))}
    written, errors = plots.write_figures(doc, str(tmp_path / "r"), com=com)
    assert errors == []
    assert sorted(p.split("/")[-1] for p in written) == sorted(plots.FIGURE_FILES)
    assert all(is_png(p) for p in written)
    best = {"design": doc["robust"]["best"]["design"]}
    sa_doc = {"kind": "sa", "config": {"friction": 0.1}, "start": doc["start"], "best": best}
    written, errors = plots.write_figures(sa_doc, str(tmp_path / "s"))  # no COM: no Fig. 5
    assert errors == [] and [p.split("/")[-1] for p in written] == list(plots.SA_FIGURES[1:])


def test_compared_designs_shows_the_robust_design_only_when_robust_feasible():
    doc = robust_doc()
    assert list(plots.compared_designs(doc)) == ["deterministic", "robust"]
    doc["robust"]["best"]["feasible"] = False
    assert list(plots.compared_designs(doc)) == ["deterministic"]
    # not robust-feasible, but delivered by the delivery check: drawn as robust_best
    doc["robust"]["delivery"] = {
        "delivered": "robust_best",
        "designs": {
            "robust_best": {"feasible_fraction": 0.5},
            "deterministic": {"feasible_fraction": 0.1},
        },
    }
    assert list(plots.compared_designs(doc)) == ["deterministic", "robust_best"]
    assert "fig13_gf1.png" in plots._figure_makers(doc, None)
    doc["robust"]["delivery"]["delivered"] = "deterministic"
    assert list(plots.compared_designs(doc)) == ["deterministic"]
    assert "fig13_gf1.png" not in plots._figure_makers(doc, None)
    del doc["robust"]
    assert list(plots.compared_designs(doc)) == ["deterministic"]


def test_plots_simulates_nothing():
    """plots draws from data: of the package it imports only designs, results documents and
    the units table (at any depth; no evaluator, engine, estimator or ``study``), and no
    JAX: ``study`` computes what needs an evaluator."""
    from test_layout import _graph

    assert _graph()["mjx_gait.plots"] == {"mjx_gait.gait", "mjx_gait.results", "mjx_gait.outcome"}
    assert "jax" not in Path(plots.__file__).read_text()
    assert not hasattr(plots, "com_trajectories") and not hasattr(plots, "parameter_sweep")
    from mjx_gait import outcome

    assert plots.UNITS is outcome.UNITS and plots.LABELS is outcome.LABELS  # one table


def test_study_write_figures_simulates_fig5_then_plots_draws(tmp_path):
    """``study.write_figures`` runs ``com_trajectories`` at the document's floor with the
    evaluator it is given and hands the trajectories to ``plots.write_figures``."""
    from mjx_gait import study

    class Trajectories:
        trajectory = True

        def __init__(self):
            self.calls = []

        def __call__(self, designs, env):
            self.calls.append((np.shape(designs), np.asarray(env).tolist()))
            com = np.cumsum(np.ones((len(designs), 240, 3)), axis=1)
            return mg.Outcome(None, None, None, None, None, com=com)

    ev = Trajectories()
    doc = robust_doc()
    sa_doc = {"kind": "sa", "config": {"friction": 0.12, "restitution": 0.3},
              "start": doc["start"], "best": doc["robust"]["best"]}  # fmt: skip
    written, errors = study.write_figures(sa_doc, str(tmp_path), evaluator=ev)
    assert errors == [] and ev.calls == [((2, 4, 5), [0.12, 0.3])]  # start and best, one call
    assert [Path(p).name for p in written] == list(plots.SA_FIGURES)


def test_one_failing_figure_keeps_the_others(tmp_path, capsys):
    doc = robust_doc()
    doc["validation"] = {"samples": 4, "designs": {"x": {"outputs": {}}}}  # broken section
    written = cli.report_figures(doc, str(tmp_path), "prog", com_figure_=False)
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("prog: warning: figure not written: fosm_vs_mc")
    assert len(written) == len(plots.FIGURE_FILES) - 2  # no fig05 (no COM), no fosm_vs_mc
    assert not list(tmp_path.glob(".tmp-*"))
    json.dumps(doc)  # the document is untouched plain JSON


def _toy_rollout(design, u):
    import jax.numpy as jnp

    from mjx_gait.rollout import Outcome

    f, r = u[0], u[1]
    return Outcome(y_d=1000.0 * f + design[0, 0], x_d=100.0 * r, r_d=0.0 * f, z_h=210.0 + 0 * f,
                   n_s=jnp.int32(240))  # fmt: skip


def test_sweep_grid_and_its_figures():
    from mjx_gait import study
    from mjx_gait.rollout import FLOOR

    ev = mg.Evaluator.from_rollout(_toy_rollout, params=FLOOR)
    designs = np.zeros((2, 4, 5))
    designs[1, 0, 0] = 5.0
    f, r = np.array([0.05, 0.2, 0.5]), np.array([0.1, 0.4])
    g = study.floor_map(designs, f, r, evaluator=ev)
    assert g.outcome.y_d.shape == (2, 3, 2) and g.feasible.shape == (2, 3, 2)
    np.testing.assert_allclose(g.outcome.y_d[1], 1000 * f[:, None] + 5 + 0 * r, rtol=1e-5)
    np.testing.assert_allclose(g.outcome.x_d[0], np.tile(100 * r, (3, 1)), rtol=1e-5)
    assert g.feasible[0].tolist() == (np.abs(100 * r) <= 30)[None].repeat(3, 0).tolist()
    one = study.sweep(designs, {"restitution": r}, evaluator=ev)
    np.testing.assert_allclose(one.outcome.y_d[0], [100.0, 100.0], rtol=1e-5)  # friction nominal
    for fig in (plots.map_figure(g, "y_d", ["a", "b"]), plots.map_figure(g, "feasible"),
                plots.sweep_figure(one, "x_d")):  # fmt: skip
        assert isinstance(fig, Figure) and fig.axes[0].get_xlabel().endswith("]")
    with pytest.raises(ValueError, match="unknown parameter"):
        study.sweep(designs, {"servo_gain": [1.0]}, evaluator=ev)
    with pytest.raises(ValueError, match="two parameters"):
        plots.map_figure(one)


def test_a_saved_figure_gets_the_umask_mode_not_0600(tmp_path):
    import os

    old = os.umask(0o022)
    try:
        path = plots.save_figure(Figure(figsize=(1, 1)), str(tmp_path / "f.png"))
    finally:
        os.umask(old)
    assert os.stat(path).st_mode & 0o777 == 0o644
