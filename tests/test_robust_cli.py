"""``python -m mjx_gait.robust`` as a user runs it: a tiny budget, its files, bad input."""

import csv
import json

import numpy as np
import pytest
from conftest import run_module

from mjx_gait import results as res


def run_cli(*args):
    return run_module("mjx_gait.robust", *args)


@pytest.fixture(scope="module")
def tiny_run(robust_tiny_run):
    return robust_tiny_run


def test_pipeline_writes_all_sections_and_tables(tiny_run):
    out, proc = tiny_run
    assert proc.returncode == 0, proc.stderr
    doc = json.loads((out / "results.json").read_text())
    assert doc["schema_version"] == res.SCHEMA_VERSION and doc["kind"] == "robust"
    assert doc["config"]["quick"] is True and doc["config"]["mc_samples"] == 4
    det = doc["deterministic"]["best"]
    assert np.asarray(det["design"]).shape == (4, 5)
    assert det["feasible"] is True  # --quick starts from mjx-sa0, which walks
    rob = doc["robust"]["best"]
    assert np.asarray(rob["design"]).shape == (4, 5)
    assert {"y_d", "sigma_y_d", "sigma_x_d", "sigma_r_d", "sigma_z_h", "n_s"} <= set(rob["outcome"])
    # the estimator, P and the floor seeds are recorded (--quick: 8 floors, renewed every 5)
    r = doc["robust"]
    assert r["estimator"] == "sample" and r["floors"] == 8 and r["screen"] == 4
    assert len(r["floor_seeds"]) == 1 and r["target"] == 0.95  # 4 iterations: one set
    assert {"feasible_fraction", "feasible_lower", "floors"} <= set(rob["outcome"])
    v = doc["validation"]
    assert v["samples"] == 4 and v["floor_seed"] not in r["floor_seeds"]
    lo, hi = v["designs"]["deterministic"]["feasible_interval_95"]
    assert 0.0 <= lo <= v["designs"]["deterministic"]["feasible_fraction"] <= hi <= 1.0
    row = v["designs"]["deterministic"]["outputs"]["y_d"]
    assert {"fosm_mean", "fosm_std", "mc_mean", "mc_std", "mc_over_fosm_std"} <= set(row)
    assert 0.0 <= v["designs"]["deterministic"]["feasible_fraction"] <= 1.0
    for name in ("tab3.csv", "tab5.csv", "tab6.csv", "validation.csv"):
        rows = list(csv.reader((out / name).open()))
        assert rows and rows[0][0] in ("iteration", "design")
    val = list(csv.DictReader((out / "validation.csv").open()))
    assert {r["output"] for r in val} == {"y_d", "x_d", "r_d", "z_h"}
    assert "Monte Carlo validation" in proc.stdout and "Summary" in proc.stdout
    run = json.loads((out / "run.json").read_text())
    assert {"deterministic_s", "validation_s", "wall_s"} <= set(run)


def test_pipeline_leaves_the_figures(tiny_run):
    from mjx_gait import plots

    out, proc = tiny_run
    assert proc.returncode == 0, proc.stderr
    assert "figure not written" not in proc.stderr, proc.stderr
    doc = json.loads((out / "results.json").read_text())
    expected = set(plots.FIGURE_FILES) | {"sweep_friction.png", "sweep_restitution.png"}
    if not doc["robust"]["best"]["feasible"]:  # tiny budget: no robust design to compare
        expected -= {f"fig{13 + i:02d}_gf{i + 1}.png" for i in range(4)}
        expected -= {"fig17_knee_ankle.png"}
    pngs = {p.name for p in out.glob("*.png")}
    assert pngs == expected, proc.stderr
    for name in pngs:
        head = (out / name).read_bytes()[:8]
        assert head == b"\x89PNG\r\n\x1a\n", name
    assert "figures in" in proc.stdout
    sweeps = json.loads((out / "sweeps.json").read_text())
    assert set(sweeps["sweeps"]) == {"friction", "restitution"}
    assert set(sweeps["sweeps"]["friction"]["designs"]) == set(doc["validation"]["designs"])
    assert not list(out.glob(".tmp-*"))


def test_robust_results_design_reads_back(tiny_run):
    out, _ = tiny_run
    doc = json.loads((out / "results.json").read_text())
    d, source = res.read_design_from(str(out / "results.json"))
    rob = doc["robust"]["best"]
    if rob["feasible"]:  # the robust best only where it is feasible, else the deterministic
        np.testing.assert_allclose(d, rob["design"])
        assert "robust best" in source
    else:
        np.testing.assert_allclose(d, doc["deterministic"]["best"]["design"])
        assert "deterministic best" in source


def test_robust_stage_skipped_when_no_feasible_design(tmp_path):
    proc = run_cli(
        "--start", "paper-initial", "--iterations", "1", "--robust-iterations", "2",
        "--mc-samples", "4", "--out", str(tmp_path),
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    doc = json.loads((tmp_path / "results.json").read_text())
    assert doc["deterministic"]["best"]["feasible"] is False  # the paper's start falls
    assert doc["robust"] is None
    assert list(doc["validation"]["designs"]) == ["deterministic"]
    assert "robust stage skipped" in proc.stdout
    assert not list(tmp_path.glob("*.png"))  # run_module passes --no-figures


@pytest.mark.parametrize(
    "args,message",
    [
        (["--target", "1.5"], "argument --target: must be in (0, 1), got 1.5"),
        (["--floors", "1"], "need floors >= 2"),
        (["--estimator", "mc"], "argument --estimator: invalid choice"),
    ],
)
def test_bad_estimator_options_get_one_line(tmp_path, args, message):
    proc = run_cli(*args, "--out", str(tmp_path / "x"))
    assert proc.returncode == 2, proc.stderr
    assert message in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "x" / "results.json").exists()
