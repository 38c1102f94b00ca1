"""``python -m mjx_gait.sensitivity``: bad input gets one line before any rollout; a tiny run
(C MuJoCo, full 4.8 s) writes its three files."""

import csv
import json

import pytest
from conftest import run_module


@pytest.mark.parametrize(("args", "message"), [
    (["--design", "nosuch"], "unknown preset or missing file 'nosuch'"),
    (["--design", "mjx-ro0", "--uncertainty", "nosuch"], "unknown error model 'nosuch'"),
    (["--design", "mjx-ro0", "--sobol-samples", "100"], "must be a power of two >= 2, got 100"),
    (["--design", "mjx-ro0", "--target", "1.5"], "--target: must be in (0, 1)"),
    ([], "the following arguments are required: --design"),
    (["--design", "mjx-ro0", "--tolerance-groups", "offset,nosuch"],
     "no factor or column 'nosuch' in error model 'hobby'"),
    (["--design", "mjx-ro0", "--tolerance-groups", " , "], "give at least one factor"),
    (["--design", "mjx-ro0", "--tolerance-groups", "all", "--parts", "sobol"],
     "--tolerance-groups applies to the tolerance part"),
])  # fmt: skip
def test_bad_input_gets_one_line(tmp_path, args, message):
    proc = run_module("mjx_gait.sensitivity", *args, "--out", str(tmp_path / "out"))
    assert proc.returncode == 2
    assert message in proc.stderr and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert not (tmp_path / "out" / "sensitivity.json").exists()


def test_a_tiny_run_writes_the_indices_the_tolerances_and_the_figure(tmp_path):
    proc = run_module(
        "mjx_gait.sensitivity", "--design", "mjx-ro0", "--sobol-samples", "2",
        "--morris-trajectories", "2", "--tolerance-samples", "2", "--check-samples", "2",
        "--collapse-samples", "2", "--tolerance-rounds", "3",
        "--out", str(tmp_path), figures=True,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    doc = json.loads((tmp_path / "sensitivity.json").read_text())
    assert doc["kind"] == "sensitivity" and doc["engine"] == "c"
    assert doc["error_model"]["name"] == "hobby"
    assert doc["collapse"]["n"] == 2 and list(doc["collapse"]["rows"])[:2] == ["all", "floor only"]
    assert doc["sobol"]["names"] == ["friction", "restitution", "offset", "stiffness", "torque",
                                     "torso_mass", "latency"]  # fmt: skip
    assert doc["sobol"]["n_evaluations"] == 2 * (7 + 2)
    assert len(doc["morris"]["names"]) == 34 and doc["morris"]["n_evaluations"] == 2 * 35
    rows = list(csv.DictReader((tmp_path / "tolerance.csv").open()))
    assert [r["factor"] for r in rows] == doc["sobol"]["names"] + ["all"]  # + every error at once
    assert rows[-1]["unit"] == "mixed" and rows[-1]["sigma"] == ""
    assert all(r["status"] in ("ok", "beyond_max", "fails_at_zero") for r in rows)
    assert doc["tolerance"]["rounds"] == 3 and doc["tolerance"]["points"] == 5
    for r in rows:  # the bracket's top: empty only where no scale failed
        assert (r["failed_scale"] == "") == (r["status"] == "beyond_max"), r
        if r["status"] == "ok":
            assert float(r["failed_scale"]) > float(r["scale"]), r
    assert (tmp_path / "sensitivity.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "Tolerance: largest sigma" in proc.stdout


def test_tolerance_groups_limit_the_search_to_those_groups(tmp_path):
    """``--parts tolerance --tolerance-groups offset,all``: the table has those two rows in that
    order, and only their rollouts are run (2 samples x 5 scales a round, plus the checks)."""
    proc = run_module(
        "mjx_gait.sensitivity", "--design", "mjx-ro0", "--parts", "tolerance",
        "--tolerance-groups", "offset,all", "--tolerance-samples", "2", "--check-samples", "2",
        "--tolerance-rounds", "1", "--out", str(tmp_path),
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    doc = json.loads((tmp_path / "sensitivity.json").read_text())
    assert [g["group"] for g in doc["tolerance"]["groups"]] == ["offset", "all"]
    rows = list(csv.DictReader((tmp_path / "tolerance.csv").open()))
    assert [r["factor"] for r in rows] == ["offset", "all"]
    checks = sum(c["n"] for c in doc["checks"])
    assert doc["rollouts"] <= 2 * 5 * 2 + checks  # s = 0 of both groups may be run once
