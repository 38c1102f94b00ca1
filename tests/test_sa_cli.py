"""``python -m mjx_gait.sa`` as a user runs it: a short run, its files, and bad input."""

import json
import subprocess
import sys

import numpy as np
import pytest

import mjx_gait as mg
from mjx_gait import results as res
from mjx_gait import search


def run_cli(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "mjx_gait.sa", "--no-progress", *args],
        capture_output=True, text=True, cwd=cwd, timeout=900,
    )  # fmt: skip


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("sa")
    proc = run_cli("--method", "sa", "--iterations", "3", "--seed", "1", "--out", str(out))
    return out, proc


def test_short_run_writes_results(short_run):
    out, proc = short_run
    assert proc.returncode == 0, proc.stderr
    doc = json.loads((out / "results.json").read_text())
    assert doc["schema_version"] == res.SCHEMA_VERSION and doc["kind"] == "sa"
    assert doc["config"]["iterations"] == 3 and doc["seed"] == 1
    assert set(doc["versions"]) == {"mjx_gait", "mujoco", "jax"}
    best = doc["best"]
    assert np.asarray(best["design"]).shape == (4, 5)
    assert set(best["outcome"]) == {"y_d", "x_d", "r_d", "z_h", "n_s"}
    assert isinstance(best["feasible"], bool)
    # the start and three proposals, for the run and each extra round it needed
    x = doc["extension"]
    assert x["budget_rounds"] == 2 and x["start"] == "start"
    assert doc["rollouts"] == 4 * (1 + x["rounds"]) and x["iterations"] == 3 * x["rounds"]
    assert x["found"] == best["feasible"] or x["rounds"] == 0
    if x["rounds"]:  # the run found no walker: it said so and went on
        assert "no feasible design after 3 iterations: up to 2 more round(s)" in proc.stdout
        assert f"extension: {x['rounds']} extra round(s)" in proc.stdout
    assert x["rounds"] == 2 or best["feasible"]  # the budget is spent only if nothing is found
    assert "Feasible results (Tab. 3)" in proc.stdout
    assert "wall_s" in json.loads((out / "run.json").read_text())
    assert "wall_s" not in doc  # timing kept apart from the results


def test_short_run_leaves_figs_5_to_9(short_run):
    from mjx_gait import plots

    out, proc = short_run
    assert proc.returncode == 0, proc.stderr
    assert "figure not written" not in proc.stderr, proc.stderr
    assert {p.name for p in out.glob("*.png")} == set(plots.SA_FIGURES)
    for name in plots.SA_FIGURES:
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name


def test_results_design_reads_back(short_run):
    out, _ = short_run
    d = res.read_design(str(out / "results.json"))
    assert d.shape == (4, 5) and mg.gait.in_bounds(d)


def test_engine_c_runs_the_search_in_c_mujoco(tmp_path):
    proc = run_cli("--engine", "c", "--iterations", "3", "--seed", "1", "--no-figures",
                   "--out", str(tmp_path))  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    doc = json.loads((tmp_path / "results.json").read_text())
    run = json.loads((tmp_path / "run.json").read_text())
    assert doc["config"]["engine"] == "c"
    # the default search (restarts, K chains): the start, then K proposals per iteration
    k = search.DEFAULTS["replicas"]
    assert doc["method"] == search.DEFAULTS["method"] == "restarts" and doc["replicas"] == k
    assert doc["rollouts"] == (1 + 3 * k) * (1 + doc["extension"]["rounds"])
    assert (run["devices"], run["chunk"]) == (1, None)  # the C engine's layout, not MJX's
    best = doc["best"]
    ref = mg.simulate_reference(np.asarray(best["design"]), friction=0.1, restitution=0.1)
    assert best["outcome"]["n_s"] == int(ref.n_s)
    assert best["outcome"]["y_d"] == pytest.approx(float(ref.y_d), abs=1e-4)  # float64, C


def test_extra_rounds_option_is_documented_and_checked():
    from mjx_gait.cli import sa

    bad = run_cli("--extra-rounds", "-1")
    assert bad.returncode == 2 and "--extra-rounds: must be >= 0" in bad.stderr, bad.stderr
    shown = run_cli("--help")
    assert shown.returncode == 0 and "--extra-rounds" in shown.stdout
    assert "default 2" in " ".join(shown.stdout.split())
    assert sa.parse_args(["--extra-rounds", "0"]).extra_rounds == 0
    assert sa.DEFAULTS["extra_rounds"] == search.ALGORITHM_DEFAULTS["extra_rounds"] == 2
