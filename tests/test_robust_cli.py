"""``python -m mjx_gait.robust`` as a user runs it: a tiny budget, its files, bad input."""

import csv
import json

import numpy as np
import pytest
from conftest import run_module

from mjx_gait import results as res
from mjx_gait import robust
from mjx_gait import uncertainty as unc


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
    assert det["feasible"] is True  # ROBUST_START (the committed robust optimum) walks
    rob = doc["robust"]["best"]
    assert np.asarray(rob["design"]).shape == (4, 5)
    assert {"y_d", "sigma_y_d", "sigma_x_d", "sigma_r_d", "sigma_z_h", "n_s"} <= set(rob["outcome"])
    # the estimator, P and the floor seeds are recorded (--quick: 8 floors, renewed every 5)
    r = doc["robust"]
    assert r["estimator"] == "sample" and r["floors"] == 8 and r["screen"] == 4
    assert len(r["floor_seeds"]) == 1  # 4 iterations: one set
    assert (r["target"], r["confidence"], r["bound"]) == (0.8, 0.8, "exact")  # reachable: 8/8
    # the verdict on the validation's fresh samples, and the hint of what to trim only where
    # it says the target was missed (4 samples cannot show 0.8: 4 of 4 give L = 0.67)
    met, line = robust.target_verdict(doc)
    assert line in proc.stdout and met is False
    assert ("which error must be trimmed to what" in proc.stdout) == (not met)
    # the tiny run starts from a robust-feasible design: the feasible branches below run
    assert rob["feasible"] and rob["outcome"]["floors"] == 8
    assert rob["outcome"]["feasible_lower"] == pytest.approx(0.2 ** (1 / 8), abs=1e-4)
    assert (doc["deterministic"]["engine"], r["engine"]) == ("c", "c")  # ROBUST_TINY
    assert {"feasible_fraction", "feasible_lower", "floors"} <= set(rob["outcome"])
    # the portfolio (on by default): three robust stages, the kept one is the robust section,
    # chosen on samples of SELECTION_STREAM (the quick budget's 16), the others recorded,
    # each stage run at its own chance weight
    port = r["portfolio"]
    assert [(m["robust_start"], m["bands"], m["chance_weight"]) for m in port["members"]] == [
        ("best", "3sigma", 100.0), ("incumbents", "none", 100.0),
        ("incumbents", "none", 1000.0)]  # fmt: skip
    assert port["selection_samples"] == 16 and len(port["others"]) == 2
    runs = list(port["others"])
    runs.insert(port["chosen"], r)
    assert [x["chance_weight"] for x in runs] == [100.0, 100.0, 1000.0]
    assert [x["bands"] for x in runs] == ["3sigma", "none", "none"]
    kept = port["members"][port["chosen"]]
    assert kept["chosen"] and kept["selection"]["feasible_fraction"] >= 0
    assert kept["best_iteration"] == rob["iteration"]
    assert "portfolio: 3 robust stages" in proc.stdout and "<- kept" in proc.stdout
    assert f"kept from robust stage {port['chosen'] + 1} of 3" in proc.stdout
    assert "incumbents, no bands, w_c 1000:" in proc.stdout
    v = doc["validation"]
    assert v["samples"] == 4 and v["floor_seed"] not in r["floor_seeds"]
    lo, hi = v["designs"]["deterministic"]["feasible_interval_95"]
    assert 0.0 <= lo <= v["designs"]["deterministic"]["feasible_fraction"] <= hi <= 1.0
    row = v["designs"]["deterministic"]["outputs"]["y_d"]
    assert {"fosm_mean", "fosm_std", "mc_mean", "mc_std", "mc_over_fosm_std"} <= set(row)
    # the interval is the exact one of k of 4 floors (k = 0..4: each end a beta quantile)
    k = round(v["designs"]["deterministic"]["feasible_fraction"] * 4)
    want = [round(float(x), 4) for x in unc.exact_interval(k, 4, 0.95)]
    assert v["designs"]["deterministic"]["feasible_interval_95"] == want
    assert v["engine"] == {"fosm": "jax", "monte_carlo": "c"}
    assert set(v["designs"]) == {"deterministic", "robust"}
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
    assert doc["robust"]["best"]["feasible"]  # so the robust figures (13-17) are expected
    pngs = {p.name for p in out.glob("*.png")}
    assert pngs == expected, proc.stderr
    for name in pngs:
        head = (out / name).read_bytes()[:8]
        assert head == b"\x89PNG\r\n\x1a\n", name
    assert "figures in" in proc.stdout
    sweeps = json.loads((out / "sweeps.json").read_text())
    assert set(sweeps["sweeps"]) == {"friction", "restitution"}
    assert set(sweeps["sweeps"]["friction"]["designs"]) == set(doc["validation"]["designs"])
    # --engine c: the samples ran in C MuJoCo, the FOSM band came from MJX's Jacobians
    for sw in sweeps["sweeps"].values():
        assert sw["engine"] == "c" and sw["fosm"] is True
        assert all(row["fosm"]["jacobian"] for row in sw["designs"].values())
    assert not list(out.glob(".tmp-*"))


def test_robust_results_design_reads_back(tiny_run):
    out, _ = tiny_run
    doc = json.loads((out / "results.json").read_text())
    d, source = res.read_design_from(str(out / "results.json"))
    rob = doc["robust"]["best"]
    assert rob["feasible"]  # the robust best where it is feasible (else the deterministic)
    np.testing.assert_allclose(d, rob["design"])
    assert "robust best" in source
    assert res.final_best(doc) is doc["robust"]["best"]


def test_robust_stage_skipped_when_no_feasible_design(tmp_path):
    proc = run_cli(
        "--start",
        "paper-initial",
        "--method",
        "sa",
        "--iterations",
        "1",
        "--extra-rounds",
        "1",
        "--robust-iterations",
        "2",
        "--mc-samples",
        "2",
        "--out",
        str(tmp_path),
    )  # fmt: skip  (1 design x 2 samples: the MJX program of a deterministic search's B <= 2)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads((tmp_path / "results.json").read_text())
    assert doc["deterministic"]["best"]["feasible"] is False  # the paper's start falls
    # ... after the extension's budget, which results.json records
    x = doc["deterministic"]["extension"]
    assert (x["budget_rounds"], x["rounds"], x["found"]) == (1, 1, False)
    assert x["iterations"] == 1 and "extension: 1 extra round(s) of 1 allowed" in proc.stdout
    assert "no feasible design after 1 iterations: up to 1 more round(s)" in proc.stdout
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
        (["--sigma-rule", "cdx"], "argument --sigma-rule: invalid choice"),
        (["--band-sigmas", "0"], "argument --band-sigmas: must be > 0, got 0"),
        (
            ["--estimator", "fosm", "--band-sigmas", "2"],
            "band_sigmas applies to the sample and sigma estimators",
        ),
        (["--estimator", "fosm", "--portfolio"], "use --no-portfolio with --estimator fosm"),
        (["--selection-samples", "0"], "argument --selection-samples: must be"),
        (["--min-y-d", "-5"], "argument --min-y-d: must be >= 0, got -5"),
        (
            ["--estimator", "fosm", "--no-portfolio", "--min-y-d", "100"],
            "min_y_d applies to the sample and sigma estimators",
        ),
        (["--screen", "0"], "argument --screen: must be"),
        (["--chance-softness", "-0.1"], "argument --chance-softness: must be >= 0"),
        (["--robust-step-start", "2"], "robust_step_start must be in (0, 1]"),
        (["--robust-t-start", "0"], "argument --robust-t-start: must be > 0"),
        (
            ["--estimator", "fosm", "--no-portfolio", "--chance-softness", "0.1"],
            "chance_softness applies to the sample and sigma estimators",
        ),
        (["--reselect", "-1"], "argument --reselect: must be"),
        (["--reselect", "3", "--estimator", "sigma"], "reselect applies to the sample estimator"),
        (
            ["--reselect", "3", "--reselect-samples", "8"],
            "reselect_samples 8 cannot show the target 0.95 at confidence 0.8",
        ),
    ],
)
def test_bad_estimator_options_get_one_line(tmp_path, args, message):
    proc = run_cli(*args, "--out", str(tmp_path / "x"))
    assert proc.returncode == 2, proc.stderr
    assert message in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "x" / "results.json").exists()


def test_the_speed_floor_and_the_screen_reach_the_config():
    """``--min-y-d`` [mm], ``--screen``, ``--chance-softness``, ``--reselect`` (and its
    samples) and the robust SA's first temperature and move size are config entries like the
    others: given, they reach the run's config (and so its checkpoint, results.json and the
    robust SA's schedule); not given, the defaults (no floor, a screen of 8, the count, no
    final selection, T 10, move 0.1) hold."""
    from mjx_gait import robust
    from mjx_gait.cli import given_options
    from mjx_gait.cli import robust as cli

    args = cli.parse_args(["--min-y-d", "100", "--screen", "32", "--chance-softness", "0.1",
                           "--robust-step-start", "0.02", "--robust-t-start", "2",
                           "--reselect", "4", "--reselect-samples", "128",
                           "--out", "x"])  # fmt: skip
    given = given_options(args, cli.ROBUST_OPTIONS)
    assert given["min_y_d"] == 100.0 and given["screen"] == 32
    assert given["chance_softness"] == 0.1
    assert (given["reselect"], given["reselect_samples"]) == (4, 128)
    cfg = robust.config(**given)
    assert cfg["min_y_d"] == 100.0 and cfg["screen"] == 32 and cfg["chance_softness"] == 0.1
    assert robust.estimator_record(cfg)["min_y_d"] == 100.0
    assert robust.estimator_record(cfg)["chance_softness"] == 0.1
    rc = robust.robust_config(cfg)  # what the robust SA is handed
    assert (rc["step_start"], rc["t_start"]) == (0.02, 2.0) and rc["step_end"] == 0.005
    plain = given_options(cli.parse_args(["--out", "x"]), cli.ROBUST_OPTIONS)
    assert "min_y_d" not in plain and "screen" not in plain and "chance_softness" not in plain
    assert robust.config(**plain)["min_y_d"] == 0.0 and robust.config(**plain)["screen"] == 8
    assert robust.config(**plain)["chance_softness"] == 0.0
    assert "reselect" not in plain and robust.config(**plain)["reselect"] == 0  # off
    rc = robust.robust_config(robust.config(**plain))
    assert (rc["step_start"], rc["t_start"]) == robust.ROBUST_STEPS["sample"][:1] + (10.0,)


@pytest.mark.parametrize("seed", [0, 1])
def test_robot_errors_get_the_studys_settings_which_reproduce_its_runs(seed, tmp_path):
    """``--uncertainty hobby`` alone: ``robust.ROBOT_DEFAULTS``, the settings the study of
    docs/real-robot.md chose; the config, from the command line and from ``robust.config``
    alike, is the one its 440-iteration runs recorded (docs/front-hobby/main-s*-440), so the
    command repeats them.  An option given wins, ``--quick``'s budget wins; ``paper``, a
    floor-only model file and the sigma estimator keep the paper's settings."""
    from pathlib import Path

    from mjx_gait import errormodel as em
    from mjx_gait import robust
    from mjx_gait.cli import robust as cli

    def cfg_of(*argv):
        return cli.run_config(cli.parse_args([*argv, "--out", str(tmp_path / "x")]))[0]

    def as_recorded(cfg):  # a config entry added since has a default that keeps the run
        return {k: cfg[k] for k in recorded}

    docs = Path(__file__).parent.parent / "docs" / "front-hobby" / f"main-s{seed}-440"
    recorded = json.loads((docs / "results.json").read_text())["config"]
    argv = ("--uncertainty", "hobby", "--seed", str(seed))
    assert as_recorded(cfg_of(*argv)) == recorded
    assert as_recorded(robust.config(uncertainty="hobby", seed=seed)) == recorded
    assert all(recorded[k] == v for k, v in robust.ROBOT_DEFAULTS.items())
    given_all = cfg_of(*argv, *cli.robot_options().split())  # --help's list, given
    assert as_recorded(given_all) == recorded
    cli_md = " ".join((Path(__file__).parent.parent / "docs" / "cli.md").read_text().split())
    assert f"`{cli.robot_options()}`" in cli_md  # and cli.md's
    paper = cfg_of("--seed", str(seed))
    assert paper == robust.config(seed=seed) and paper["target"] == 0.95
    assert (paper["bands"], paper["chance_weight"], paper["screen"]) == ("3sigma", 100.0, 8)
    assert paper["engine"] == "jax" and paper["portfolio"] and paper["min_y_d"] == 0.0
    assert (paper["robust_iterations"], paper["reselect"]) == (200, 0)
    given = cfg_of(*argv, "--target", "0.8", "--portfolio", "--engine", "jax")
    assert (given["target"], given["portfolio"], given["engine"]) == (0.8, True, "jax")
    assert given["min_y_d"] == 100.0 and given["bands"] == "none"  # the rest as the study's
    quick = cfg_of(*argv, "--quick")
    assert quick == robust.config(quick=True, uncertainty="hobby", seed=seed)
    assert (quick["target"], quick["screen"], quick["robust_iterations"]) == (0.8, 4, 10)
    assert quick["chance_weight"] == 1000.0 and quick["reselect"] == 8
    floor_file = tmp_path / "floor.json"
    floor_file.write_text(json.dumps(em.load("hobby").floor_alone().to_dict()))
    assert em.load(str(floor_file)).floor_only
    assert cfg_of("--uncertainty", str(floor_file))["target"] == 0.95
    sigma = cfg_of(*argv, "--estimator", "sigma")
    assert sigma["target"] == 0.95 and sigma["engine"] == "jax" and sigma["portfolio"]


def test_the_sigma_rule_reaches_the_config():
    """``--sigma-rule cd`` (central differences) is a config entry: given, it reaches the
    config and the robust record with its 2n + 1 points; not given, the unscented
    transform."""
    from mjx_gait import robust
    from mjx_gait.cli import given_options
    from mjx_gait.cli import robust as cli

    args = cli.parse_args(["--estimator", "sigma", "--sigma-rule", "cd", "--uncertainty",
                           "hobby", "--out", "x"])  # fmt: skip
    cfg = robust.config(**given_options(args, cli.ROBUST_OPTIONS))
    assert cfg["sigma_rule"] == "cd"
    rec = robust.estimator_record(cfg)
    assert rec["sigma_rule"] == "cd" and rec["floors"] == 2 * robust.error_model(cfg).D + 1
    plain = given_options(cli.parse_args(["--out", "x"]), cli.ROBUST_OPTIONS)
    assert "sigma_rule" not in plain and robust.config(**plain)["sigma_rule"] == "ut"


def _toy_rollout(design, u):
    """Linear in the floor (no MJX compile): the stand-in of the MJX evaluator for FOSM."""
    import jax.numpy as jnp

    from mjx_gait.outcome import Outcome

    v = jnp.array([100.0, 1.0, 0.5, 215.0]) + jnp.array([30.0, -4.0, 2.0, 0.1]) * u[0]
    return Outcome(v[0], v[1], v[2], v[3], jnp.array(240, jnp.int32))


@pytest.mark.parametrize("estimator", ["sample", "fosm"])
def test_engine_c_runs_every_value_stage_in_c_and_fosm_in_mjx(estimator):
    """``--engine c``: the deterministic stage, a sample robust stage and the Monte Carlo on
    the C evaluator (0.2 s horizon here), FOSM (the fosm robust stage, the validation's FOSM
    column) on an MJX evaluator built only when asked for; results.json records each."""
    import mjx_gait as mg
    from mjx_gait import robust
    from mjx_gait.rollout import FLOOR

    evc = mg.make_evaluator(engine="c", n_output_steps=10, early_stop=True)
    built = []

    def fosm_evaluator():
        built.append(mg.Evaluator.from_rollout(_toy_rollout, params=FLOOR, n_output_steps=10))
        return built[-1]

    cfg = robust.config(quick=True, method="sa", iterations=2, robust_iterations=2,
                        mc_samples=4, estimator=estimator)  # fmt: skip
    start = mg.PRESETS["mjx-sa0"]
    doc, _ = robust.pipeline(evc, start, cfg, progress=False, fosm_evaluate=fosm_evaluator)
    evc.close()
    assert len(built) == 1  # built once, for the FOSM parts only
    assert doc["deterministic"]["best"]["feasible"]  # 0.2 s: mjx-sa0 stands
    assert doc["deterministic"]["engine"] == "c"
    assert doc["robust"]["engine"] == ("c" if estimator == "sample" else "jax")
    assert doc["validation"]["engine"] == {"fosm": "jax", "monte_carlo": "c"}
    assert robust.stage_engines(doc)["validation monte carlo"] == "c"
    if estimator == "sample":
        assert doc["robust"]["best"]["outcome"]["floors"] == 8


def test_a_final_selection_in_the_pipeline_delivers_its_pick():
    """``reselect``: the robust stage's last candidates (one renewal in 6 iterations at
    ``renew_every`` 5, so a stage best and the end's best) run on fresh samples of
    RESELECT_STREAM; ``robust.best`` is the pick, scored there, and the validation runs it
    (C, 0.2 s horizon)."""
    import mjx_gait as mg
    from mjx_gait import robust

    evc = mg.make_evaluator(engine="c", n_output_steps=10, early_stop=True)
    cfg = robust.config(quick=True, method="sa", iterations=2, robust_iterations=6,
                        mc_samples=4, portfolio=False, reselect=2,
                        reselect_samples=16)  # fmt: skip
    fosm = mg.Evaluator.from_rollout(_toy_rollout, params=evc.params, n_output_steps=10)
    doc, _ = robust.pipeline(evc, mg.PRESETS["mjx-sa0"], cfg, progress=False,
                             fosm_evaluate=fosm)  # fmt: skip
    evc.close()
    rob = doc["robust"]
    assert [r["iteration"] for r in rob["stage_bests"]] == [5]
    sel = rob["reselection"]
    assert sel["samples"] == 16 and 1 <= len(sel["candidates"]) <= 2
    pick = sel["candidates"][sel["chosen"]]
    det = np.asarray(doc["deterministic"]["best"]["design"], float)  # the robust stage's start
    in_loop = np.asarray(sel["in_loop_best"]["design"], float)
    assert sel["candidates"][0]["start"] is bool(np.allclose(in_loop, det, rtol=0, atol=1e-4))
    assert rob["best"]["iteration"] == pick["iteration"]
    assert rob["best"]["outcome"]["floors"] == 16 and rob["best"]["feasible"] is pick[
        "robust_feasible"]  # fmt: skip
    assert sel["in_loop_best"]["outcome"]["floors"] == robust.QUICK["floors"]
    designs = doc["validation"]["designs"]
    if rob["best"]["design"] != doc["deterministic"]["best"]["design"]:
        assert list(designs)[1] == ("robust" if rob["best"]["feasible"] else "robust_best")
    json.dumps(doc, allow_nan=False)  # results.json holds it


_CLI_ENGINE_C = """
import sys
import mjx_gait.evaluator as E
from mjx_gait.rollout import FLOOR
from test_robust_cli import _toy_rollout

real = E.make_evaluator
def make_evaluator(model=None, **kw):  # MJX -> the analytic stand-in (no compile); C as is
    if kw.get("engine", "jax") == "c":
        return real(model, **kw)
    print("built the MJX evaluator")
    return E.Evaluator.from_rollout(_toy_rollout, params=FLOOR)
E.make_evaluator = make_evaluator
from mjx_gait.cli import robust
sys.exit(robust.main(sys.argv[1:]))
"""


def test_the_command_with_engine_c_records_its_engines(tmp_path):
    """``python -m mjx_gait.robust --engine c`` (its main, with the MJX evaluator replaced
    by an analytic stand-in): C for the value stages, MJX built once, for FOSM."""
    import subprocess
    import sys
    from pathlib import Path

    proc = subprocess.run(
        [sys.executable, "-c", _CLI_ENGINE_C, "--engine", "c", "--quick", "--method", "sa",
         "--iterations", "2", "--robust-iterations", "2", "--mc-samples", "4", "--no-progress",
         "--no-figures", "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=900, cwd=Path(__file__).parent,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.count("built the MJX evaluator") == 1
    doc = json.loads((tmp_path / "results.json").read_text())
    assert (doc["deterministic"]["engine"], doc["robust"]["engine"]) == ("c", "c")
    assert doc["validation"]["engine"] == {"fosm": "jax", "monte_carlo": "c"}
    assert "engines: deterministic c, robust c" in proc.stdout


def test_a_values_only_evaluator_without_a_fosm_one_is_refused_before_any_stage():
    import mjx_gait as mg
    from mjx_gait import robust

    evc = mg.make_evaluator(engine="c", n_output_steps=10)
    cfg = robust.config(quick=True, method="sa", iterations=1, robust_iterations=1)
    with pytest.raises(ValueError, match="'c' evaluator gives values only: pass fosm_evaluate="):
        robust.pipeline(evc, mg.PRESETS["mjx-sa0"], cfg, progress=False)
    evc.close()


class _Spy:
    """An evaluator that records the env of every call and passes it on."""

    def __init__(self, ev):
        self.ev, self.envs = ev, []
        for k in ("engine", "gives_jacobians", "params", "n_output_steps", "n_params", "nominal"):
            setattr(self, k, getattr(ev, k))

    def __call__(self, designs, env):
        self.envs.append(np.asarray(env, float))
        return self.ev(designs, env)


def test_a_run_under_hobby_samples_the_error_model_and_validates_on_held_out_models():
    """``config(uncertainty="hobby")``: the deterministic stage runs the error-free robot
    (``ErrorModel.nominal``), the robust stage the model's quasi-random samples most
    extreme first, the validation independent samples of it, of hobby x 1.5 and of its
    floor alone, each on fresh seeds; results record the model.  A speed floor of 500 mm
    keeps every design from robust-feasible, so the delivery check runs its best by F and
    the deterministic best on samples of DELIVERY_STREAM before the validation (C, 0.2 s
    horizon)."""
    import mjx_gait as mg
    from mjx_gait import errormodel as em
    from mjx_gait import robust

    hobby = em.load("hobby")
    evc = mg.make_evaluator(engine="c", n_output_steps=10, params=hobby.parameters())
    spy = _Spy(evc)
    fosm = mg.Evaluator.from_rollout(_toy_rollout, params=hobby.parameters(), n_output_steps=10)
    cfg = robust.config(quick=True, method="sa", iterations=1, robust_iterations=1,
                        mc_samples=4, uncertainty="hobby", min_y_d=500.0)  # fmt: skip
    assert robust.error_model(cfg).columns == hobby.columns
    doc, _ = robust.pipeline(spy, mg.PRESETS["mjx-sa0"], cfg, progress=False,
                             fosm_evaluate=fosm)  # fmt: skip
    evc.close()
    assert doc["config"]["error_model"]["name"] == "hobby"
    assert all(e.shape == (hobby.D,) for e in spy.envs[:2])  # the deterministic stage
    np.testing.assert_array_equal(spy.envs[0], hobby.nominal)
    robust_envs = [e for e in spy.envs if e.ndim == 3 and e.shape[1] == robust.QUICK["screen"]]
    pts = hobby.sample(robust.QUICK["floors"], robust.floor_seed(robust.OPTIMIZER_STREAM, 0, 0))
    screen = pts[np.argsort(-hobby.distance(pts), kind="stable")][: robust.QUICK["screen"]]
    np.testing.assert_array_equal(robust_envs[0][0], screen)  # most extreme first
    v = doc["validation"]
    assert v["error_model"] == "hobby" and v["engine"]["monte_carlo"] == "c"
    np.testing.assert_array_equal(spy.envs[-3][0], hobby.random(4, v["floor_seed"]))
    held = v["held_out"]
    assert (held["wider"]["error_model"], held["floor_only"]["error_model"]) == (
        "hobby×1.5",
        "hobby floor only",
    )
    seeds = {v["floor_seed"], held["wider"]["floor_seed"], held["floor_only"]["floor_seed"]}
    assert len(seeds) == 3
    np.testing.assert_array_equal(spy.envs[-1][0], hobby.floor_alone().random(
        4, held["floor_only"]["floor_seed"]))  # fmt: skip
    for h in held.values():
        d = h["designs"]["deterministic"]
        lo, hi = d["feasible_interval_95"]
        assert lo <= d["feasible_fraction"] <= hi and 0 <= d["standing_fraction"] <= 1
    assert "held out (floor only: hobby floor only" in robust.format_validation(v)
    rob = doc["robust"]
    check = rob["delivery"]
    assert not rob["best"]["feasible"] and check["samples"] == robust.QUICK["delivery_samples"]
    assert check["seed"] == robust.floor_seed(robust.DELIVERY_STREAM, 0)
    # the last call on 16 samples before the validation's three (ROBOT_DEFAULTS' final
    # selection, on --quick's 16 samples, runs before it)
    i = max(j for j, e in enumerate(spy.envs[:-3]) if e.ndim == 3 and e.shape[1] == 16)
    np.testing.assert_array_equal(spy.envs[i][0], hobby.random(16, check["seed"]))
    assert doc["robust"]["reselection"]["samples"] == 16
    name = check["delivered"]
    assert (res.final_best(doc) is rob["best"]) == (name == "robust_best")
    assert list(v["designs"]) == ["deterministic", "robust_best"]
    assert "delivered design: " in robust.summary(doc, {})
    hint = robust.trim_hint(doc, "runs/h/results.json")
    assert cfg["target"] == 0.8  # --quick's
    assert hint == ("which error must be trimmed to what for the target 0.8: "
                    "python -m mjx_gait.sensitivity --design runs/h/results.json --uncertainty "
                    "hobby --parts tolerance --target 0.8")  # fmt: skip
    from mjx_gait.cli import sensitivity as sens_cli

    sens = sens_cli.parse_args(hint.split(": python -m mjx_gait.sensitivity ")[1].split())
    assert (sens.design, sens.uncertainty, sens.parts, sens.target) == (
        "runs/h/results.json",
        "hobby",
        ("tolerance",),
        0.8,
    )  # the command is one it takes
    # the judge is the validation: here the 500 mm speed floor is short on fresh samples
    fig = v["designs"][name]
    verdict = robust.target_verdict(doc)
    assert verdict[0] is False and "speed floor 500 mm: short" in verdict[1]

    assert fig["feasible_count"] == round(fig["feasible_fraction"] * v["samples"])

    def fresh(k, mean_y_d, n=1024):  # the delivered design's figures: k of n fresh samples
        return {**doc, "validation": {**v, "samples": n, "designs": {**v["designs"], name: {
            **fig, "feasible_fraction": round(k / n, 4), "feasible_count": k,
            "mc_mean_y_d": mean_y_d}}}}  # fmt: skip

    met = fresh(1024, 501.0)  # 1024 of 1024 at 501 mm
    assert robust.target_verdict(met)[0] is True and robust.trim_hint(met, "x") is None
    # fast enough but 799 of 1024 (0.78): its Clopper-Pearson bound at 0.8 is below 0.8
    from scipy.stats import beta

    slow = fresh(799, 501.0)
    verdict = robust.target_verdict(slow)
    lower = beta.ppf(1 - 0.8, 799, 1024 - 799 + 1)
    assert lower < 0.8 and verdict[0] is False and "799 of the validation's 1024" in verdict[1]
    assert f"lower bound {lower:.3f} at confidence 0.8" in verdict[1]
    assert robust.trim_hint(slow, "x") is not None
    # the count is the stored one, not the 4-decimal fraction times n (0.9 of 20000 is 18000)
    assert "17999 of the validation's 20000" in robust.target_verdict(fresh(17999, 501, 20000))[1]
    before = fresh(799, 501.0)  # a results file from before the count: k from the fraction
    del before["validation"]["designs"][name]["feasible_count"]
    assert "799 of the validation's 1024" in robust.target_verdict(before)[1]
    # robust-feasible on the stage's own samples is not enough: fresh ones 500 mm short
    stage_only = {**doc, "robust": {**rob, "best": {**rob["best"], "feasible": True}},
                  "validation": {**v, "designs": {"robust": fig}}}  # fmt: skip
    verdict = robust.target_verdict(stage_only)
    assert verdict[0] is False and "speed floor 500 mm: short" in verdict[1]
    assert "though it was robust-feasible" in verdict[1]
    assert robust.trim_hint(stage_only, "x").startswith("which error must be trimmed")
    assert robust.trim_hint({**doc, "robust": None}, "x") is None
    assert robust.trim_hint({**doc, "config": {**doc["config"], "estimator": "fosm"}}, "x") is None


def test_the_trim_line_names_the_runs_own_error_model_when_its_floor_was_changed(tmp_path):
    """A run whose floor --friction/--restitution/--sigma changed samples a model that is
    not the preset: the trim line then passes the results file as --uncertainty, and the
    sensitivity command's loader reads the recorded model back from it (an older results
    file without one: the paper's floor of its config)."""
    from mjx_gait import errormodel as em
    from mjx_gait import robust

    hobby = em.load("hobby")
    moved = hobby.with_floor([0.2, 0.1], [0.03, 0.01])
    base = {"robust": {"best": {"feasible": False}},
            "config": {"target": 0.9, "estimator": "sample", "uncertainty": "hobby",
                       "mean": [0.1, 0.1], "sigma": [0.01, 0.01]}}  # fmt: skip
    as_run = {**base, "config": {**base["config"], "error_model": hobby.to_dict()}}
    assert "--uncertainty hobby --parts" in robust.trim_hint(as_run, "r.json")
    path = tmp_path / "results.json"
    changed = {**base, "config": {**base["config"], "error_model": moved.to_dict()}}
    path.write_text(json.dumps(changed))
    assert f"--uncertainty {path} --parts" in robust.trim_hint(changed, str(path))
    back = em.load(str(path))
    assert back.to_dict() == moved.to_dict() and back.columns == hobby.columns
    np.testing.assert_allclose(back.floor()[0], [0.2, 0.1])
    np.testing.assert_allclose(back.floor()[1], [0.03, 0.01])
    old = tmp_path / "old.json"  # written before error models were recorded
    old.write_text(json.dumps({"config": {"mean": [0.12, 0.1], "sigma": [0.02, 0.01]}}))
    np.testing.assert_allclose(em.load(str(old)).floor()[1], [0.02, 0.01])
    bare = tmp_path / "bare.json"
    bare.write_text(json.dumps({"config": {"target": 0.9}}))
    with pytest.raises(ValueError, match="records no error model"):
        em.load(str(bare))


@pytest.mark.parametrize(("args", "message"), [
    (["--uncertainty", "nosuch"], "unknown error model 'nosuch': not a preset"),
    (["--uncertainty", "missing.toml"], "error model file 'missing.toml' not found"),
    (["--held-out-scale", "-1"], "--held-out-scale: must be >= 0"),
])  # fmt: skip
def test_a_bad_error_model_gets_one_line(tmp_path, args, message):
    proc = run_module("mjx_gait.robust", *args, "--out", str(tmp_path / "out"))
    assert proc.returncode == 2
    assert message in proc.stderr and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert not (tmp_path / "out" / "results.json").exists()


_CLI_HOBBY = """
import os, sys
import mjx_gait.evaluator as E
import mjx_gait.search as S
from test_robust_cli import _toy_rollout

real = E.make_evaluator
def make_evaluator(model=None, **kw):  # MJX -> the analytic stand-in (no compile); C as is
    if kw.get("engine", "jax") == "c":
        return real(model, **kw)
    return E.Evaluator.from_rollout(_toy_rollout, params=kw["params"])
E.make_evaluator = make_evaluator
stop = int(os.environ.get("STOP_AT_ROBUST_SAVE", "0"))
member = int(os.environ.get("STOP_IN_MEMBER", "0"))  # 0: the portfolio's first robust stage
saves = []
real_save = S.save_snapshot
def save_snapshot(path, snap, meta):  # Ctrl-C right after that member's stop-th checkpoint
    real_save(path, snap, meta)
    if meta["stage"] == "robust" and len(meta["robust_members"]) == member:
        saves.append(1)
        if len(saves) == stop:
            raise KeyboardInterrupt
S.save_snapshot = save_snapshot
from mjx_gait.cli import robust
sys.exit(robust.main(sys.argv[1:]))
"""


def test_a_resumed_run_with_an_error_model_is_byte_identical(tmp_path):
    """``--uncertainty hobby --engine c`` (C MuJoCo, full 4.8 s; FOSM on an analytic
    stand-in) with the three-stage portfolio (``--portfolio --bands 3sigma --chance-weight
    100``, not ROBOT_DEFAULTS'): stopped after the second checkpoint of the portfolio's first
    robust stage, and of its third, and resumed, the run writes the results and tables of
    the uninterrupted run, byte for byte."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    def run(out, *extra, stop=0, member=0):
        return subprocess.run(
            [sys.executable, "-c", _CLI_HOBBY, "--uncertainty", "hobby", "--engine", "c",
             "--quick", "--method", "sa", "--iterations", "2", "--robust-iterations", "4",
             "--mc-samples", "4", "--checkpoint-every", "1", "--no-progress", "--no-figures",
             "--portfolio", "--bands", "3sigma", "--chance-weight", "100", "--reselect", "0",
             "--out", str(out), *extra],
            capture_output=True, text=True, timeout=900, cwd=Path(__file__).parent,
            env={**os.environ, "STOP_AT_ROBUST_SAVE": str(stop), "STOP_IN_MEMBER": str(member)},
        )  # fmt: skip

    ref = run(tmp_path / "ref")
    assert ref.returncode == 0, ref.stderr
    doc = json.loads((tmp_path / "ref" / "results.json").read_text())
    assert doc["config"]["error_model"]["name"] == "hobby"
    assert len(doc["robust"]["portfolio"]["members"]) == 3
    for member in (0, 2):  # inside the first stage, and inside the last with two finished
        cut = tmp_path / f"cut{member}"
        proc = run(cut, stop=2, member=member)
        assert proc.returncode == 130 and "--resume" in proc.stderr, proc.stderr
        meta, _ = ckpt_load(cut)
        assert len(meta["robust_members"]) == member
        resumed = subprocess.run(
            [sys.executable, "-c", _CLI_HOBBY, "--resume", str(cut), "--no-progress",
             "--no-figures"], capture_output=True, text=True, timeout=900,
            cwd=Path(__file__).parent,
        )  # fmt: skip
        assert resumed.returncode == 0, resumed.stderr
        for name in ("results.json", "tab3.csv", "tab5.csv", "tab6.csv", "validation.csv"):
            assert (tmp_path / "ref" / name).read_bytes() == (cut / name).read_bytes(), name


def ckpt_load(folder):
    from mjx_gait import checkpoint as ckpt

    return ckpt.load(str(folder / ckpt.FILENAME))
