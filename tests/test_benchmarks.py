"""The benchmark scripts still run against the package as it is now (tiny budgets, C MuJoCo).

Nothing is timed here (timing belongs in a benchmark's own run): these tests catch a script
that a change of the package has broken, as fc9ddd2 broke ``benchmarks/engine_c.py``'s
host-side breakdown (``CEvaluator._controls`` gained the env rows) without any test noticing.
Each runs in seconds: 2 to 70 rollouts of the full 4.8 s."""

from __future__ import annotations

import json
import os
import subprocess
import sys

from conftest import ROOT

RUN = os.path.join(ROOT, "docs", "front-hobby", "main-s0-440")  # a committed hobby run


def _bench(name, *args, timeout=600):
    return subprocess.run(
        [sys.executable, os.path.join(ROOT, "benchmarks", f"{name}.py"), *args],
        capture_output=True, text=True, timeout=timeout, cwd=ROOT,
    )  # fmt: skip


def _last_json(stdout):
    return json.loads(stdout.strip().splitlines()[-1])


def test_engine_c_benchmark_runs_and_breaks_down_the_host_side():
    r = _bench("engine_c", "--designs", "2", "--floors", "1", "--repeats", "1", "--json")
    assert r.returncode == 0, r.stderr[-2000:]
    fig = _last_json(r.stdout)
    assert fig["batch"] == 2 and fig["raw_rollouts_per_s"] > 0 and fig["ratio"] > 0
    assert set(fig["host"]) == {"controls_s", "models_s", "outputs_s"}


def test_front_benchmark_validates_a_committed_run(tmp_path):
    r = _bench("front", RUN, "--samples", "4", "--out", str(tmp_path), "--json")
    assert r.returncode == 0, r.stderr[-2000:]
    doc = _last_json(r.stdout)
    (name,) = doc["designs"]
    assert doc["samples"] == 4 and doc["designs"][name]["iteration"] == 350
    for part in ("hobby", "floor_only"):
        v = doc["validation"][name][part]
        assert 0.0 <= v["feasible_fraction"] <= v["standing_fraction"] <= 1.0
        lo, hi = v["interval_95"]
        assert lo <= v["feasible_fraction"] <= hi
        assert 50.0 < v["mean_y_d"] < 200.0  # mm: the run's 108 mm gait walks


def test_delivery_check_benchmark_names_what_it_delivers():
    r = _bench("delivery_check", RUN, "--samples", "4")
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.count("<- delivered") == 1


def test_robust_study_benchmark_runs_a_config_and_refuses_a_bad_one_in_one_line(tmp_path):
    common = ["--start", RUN, "--proposals", "2", "--samples", "4", "--seeds", "1"]
    r = _bench("robust_study", *common, "--config", "sa=sa:1:32", "--out", str(tmp_path),
               "--json")  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    doc = _last_json(r.stdout)
    rows = doc["rows"]
    assert len(rows) == 1 and rows[0]["config"] == "sa" and rows[0]["iterations"] == 2
    # 4 floors cannot show P(feasible) >= 0.9 at confidence 0.9: refused before any rollout
    bad = _bench("robust_study", *common, "--config", "tiny=sa:1:4", "--out", str(tmp_path))
    assert bad.returncode == 2
    (line,) = bad.stderr.strip().splitlines()
    assert line.startswith("robust_study.py: error: --config tiny:") and "unreachable" in line
    # a run folder that is not there: one line too (benchmarks/_entry.py), as for every script
    gone = _bench("front", str(tmp_path / "nothing-here"), "--samples", "4")
    assert gone.returncode == 2
    (line,) = gone.stderr.strip().splitlines()
    assert line.startswith("front.py: error: ") and "nothing-here" in line


def test_startup_benchmark_runs():
    r = _bench("startup", "--repeats", "1")
    assert r.returncode == 0, r.stderr[-2000:]
    assert sum("median" in line for line in r.stdout.splitlines()) == 4


def test_search_benchmark_refuses_a_bad_method_before_measuring_anything(tmp_path):
    # each is refused in one line before the MJX cost (a compile, about 40 s) is measured:
    # "sa:4" would be labelled sa and budgeted at t(4)
    for bad, words in (("foo:8", "unknown method 'foo'"), ("chains:x", "not a whole number"),
                       ("sa:4", "1 for sa")):  # fmt: skip
        r = _bench("search", "--methods", bad, "--seeds", "0", "--out", str(tmp_path), timeout=60)
        assert r.returncode == 2, r.stderr[-2000:]
        (line,) = r.stderr.strip().splitlines()
        assert line.startswith("search.py: error: --methods") and words in line
    assert not os.listdir(tmp_path)


def test_incumbents_benchmark_scores_every_incumbent_of_a_run():
    r = _bench("incumbents", RUN, "--samples", "2", "--json")
    assert r.returncode == 0, r.stderr[-2000:]
    doc = _last_json(r.stdout)
    with open(os.path.join(RUN, "results.json")) as fh:
        history = json.load(fh)["deterministic"]["history"]
    assert [row["iteration"] for row in doc["rows"]] == [h["iteration"] for h in history
                                                         if "design" in h]  # fmt: skip
    for row in doc["rows"]:
        assert row["feasible_fraction"] in (0.0, 0.5, 1.0)
        lo, hi = row["interval_95"]
        assert lo <= row["feasible_fraction"] <= hi
    bad = _bench("incumbents", RUN, "--uncertainty", "nope")
    assert bad.returncode == 2
    (line,) = bad.stderr.strip().splitlines()
    assert line.startswith("incumbents.py: error: unknown error model 'nope'")


def test_every_benchmark_answers_help_and_a_bad_option_in_one_line():
    # the scripts no other test runs (their real runs take minutes) at least load and parse:
    # a broken module-level import or parser fails here (imports inside main() do not)
    names = sorted(f[:-3] for f in os.listdir(os.path.join(ROOT, "benchmarks"))
                   if f.endswith(".py") and not f.startswith("_"))  # fmt: skip
    assert {"throughput", "estimators", "restitution", "timestep_study"} <= set(names)
    for name in names:
        r = _bench(name, "--help", timeout=120)
        assert r.returncode == 0 and r.stdout.startswith("usage: "), (name, r.stderr[-2000:])
        bad = _bench(name, "--no-such-option", timeout=120)
        last = bad.stderr.strip().splitlines()[-1]  # argparse's usage, then its one error
        assert bad.returncode == 2 and last.startswith(f"{name}.py: error: "), (name, last)


def test_tolerance_fine_refuses_an_unknown_error_model_in_one_line(tmp_path):
    out = tmp_path / "t.json"
    r = _bench("tolerance_fine", "paper-ro738", str(out), "--uncertainty", "nope", timeout=120)
    assert r.returncode == 2, r.stderr[-2000:]
    (line,) = r.stderr.strip().splitlines()
    assert line.startswith("tolerance_fine.py: error: ") and "nope" in line
    assert not out.exists()
