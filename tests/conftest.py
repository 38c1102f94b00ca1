"""Session set-up: two host CPU devices, the persistent compilation cache, shared evaluators.

``runtime.configure`` runs here, before any test touches JAX, so the backend
starts with 2 host devices (the 1-vs-2-device tests need them) and compiled
programs are cached in ``.jax_cache/`` at the repository root (git-ignored).

float32 is the setting of every test, as of the commands; float64
(``jax_enable_x64``) is on only inside a test marked ``@pytest.mark.x64`` and
inside the fixtures that build or call float64 evaluators.  A test that leaves
it switched on fails.

The suite runs on 2 pytest-xdist workers (``-n 2 --dist loadgroup``, pyproject):
each worker compiles the evaluators its tests use, once (session fixtures; the
program store and the compilation cache are shared on disk).
"""

import os
from pathlib import Path

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
_flags = os.environ.get("XLA_FLAGS", "")
if "xla_force_host_platform_device_count" not in _flags:
    os.environ["XLA_FLAGS"] = (_flags + " --xla_force_host_platform_device_count=2").strip()

from mjx_gait import runtime  # noqa: E402

os.environ.setdefault(runtime.CACHE_ENV, os.path.join(ROOT, ".jax_cache"))  # CLI subprocesses too
runtime.configure(cache_dir=os.environ[runtime.CACHE_ENV])

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

import mjx_gait as mg  # noqa: E402

STAND_SWAY = np.zeros((4, 5))
STAND_SWAY[0, 2] = 7.5  # sway only: c_1 = 7.5 (its bounds are 5..10), every other entry 0

# A forward walker (Y_d ≈ 200 mm) found by a quick simulated annealing on this model.
WALKER = np.array(
    [
        [-1.0135735499386662, 0.0, 7.894613851807488, 0.0, 0.0],
        [3.1361230306854697, 10.51099198656629, -8.614147693902295, -0.743385949730249,
         -0.10992058649507094],
        [6.023231497784893, -4.10138844618938, -10.131492712939652, -7.952534102872567,
         -0.17464147864176813],
        [-2.5997996235214167, -3.652763812531196, 5.500142176582838, 0.791614845318354,
         0.6479516379964894],
    ]
)  # fmt: skip


def blend(design, s):
    """STAND_SWAY + s (design − STAND_SWAY): gentler versions of a gait (still in bounds)."""
    return STAND_SWAY + s * (np.asarray(design) - STAND_SWAY)


def outcome_in_batches(ev, designs, env, batch=8):
    """``ev(designs, env)`` as calls of ``batch`` designs, joined (numpy leaves): a test
    calls the float64 evaluators at the batch sizes other tests already compile, so no
    further float64 program is compiled for another batch size."""
    parts = [ev(designs[i : i + batch], env) for i in range(0, len(designs), batch)]
    return jax.tree_util.tree_map(lambda *xs: np.concatenate([np.asarray(x) for x in xs]), *parts)


@pytest.fixture(scope="session")
def devices():
    devs = jax.local_devices()
    assert len(devs) >= 2, f"tests need 2 host devices, got {devs}"
    return devs


@pytest.fixture(scope="session")
def ev32():
    """Float32 evaluator, full 4.8 s, over all (2) devices."""
    return mg.make_evaluator()


@pytest.fixture(autouse=True)
def _float64_only_where_marked(request):
    """``@pytest.mark.x64``: float64 on for the test; elsewhere it must stay off."""
    if request.node.get_closest_marker("x64") is not None:
        with jax.enable_x64(True):
            yield
        return
    assert not jax.config.jax_enable_x64, "float64 was left on before this test"
    yield
    assert not jax.config.jax_enable_x64, "this test switched float64 on for the process"


@pytest.fixture(scope="session")
def ev64():
    """Float64 evaluator, full 4.8 s, over all devices (call it under x64)."""
    with jax.enable_x64(True):
        return mg.make_evaluator(dtype=jnp.float64)


@pytest.fixture(scope="session")
def ev64_short():
    """Float64 evaluator over 1.2 s (60 steps) for tests about logic (call it under x64)."""
    with jax.enable_x64(True):
        return mg.make_evaluator(dtype=jnp.float64, n_output_steps=60)


# ``python -m mjx_gait.robust`` with a tiny budget: shared by the CLI and reliability tests
# from the committed seed-0 robust optimum (its results file), so that the robust stage
# has a robust-feasible design and the tests' feasible branches run
ROBUST_START = str(Path(__file__).parents[1] / "docs" / "robust-sample-seed0" / "results.json")
# The value stages run in C MuJoCo (``--engine c``; FOSM and the sweeps' band stay MJX):
# the MJX pipeline is notebook 03's and test_robust_stage_skipped_when_no_feasible_design's,
# and C spares this run the MJX value programs (at 2, 4 and 8 rollouts) of its stages
ROBUST_TINY = ["--quick", "--method", "sa", "--iterations", "2", "--robust-iterations", "4",
               "--mc-samples", "4", "--checkpoint-every", "1", "--start", ROBUST_START,
               "--engine", "c"]  # fmt: skip


def run_module(module, *args, figures=False, **kw):
    """``python -m module --no-progress *args``; ``--no-figures`` too unless ``figures``
    (the figures' trajectory compile is paid once, by ``robust_tiny_run``)."""
    import subprocess
    import sys

    extra = [] if figures else ["--no-figures"]
    return subprocess.run(
        [sys.executable, "-m", module, "--no-progress", *extra, *args],
        capture_output=True, text=True, timeout=900, **kw,
    )  # fmt: skip


@pytest.fixture(scope="session")
def robust_tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("robust")
    return out, run_module("mjx_gait.robust", *ROBUST_TINY, "--out", str(out), figures=True)


#: tests that share an expensive session (or module) fixture run on one xdist worker
#: (loadgroup), so each fixture's programs are compiled once per run, not once per worker
#: (docs/performance.md, "The main job and the test suite")
_GROUPS = (
    ("robust_tiny_run", "robust-tiny-run"),
    ("ev64", "float64-full"),
    ("ev64_short", "float64-short"),
    ("ev32", "float32-full"),
    ("three_floors", "solver-three-floors"),  # test_solver's module fixture (float64 solves)
)


def pytest_collection_modifyitems(config, items):
    """Group the tests (see ``_GROUPS``) and order the work units longest first, so that
    two workers finish close together: the groups (largest first), then the notebooks,
    then the rest in file order (xdist hands out work units in collection order)."""
    rank = {group: i for i, (_, group) in enumerate(_SCHEDULE)}
    keys = {}
    for i, item in enumerate(items):
        group = next((g for fixture, g in _GROUPS if fixture in item.fixturenames), None)
        if group is not None:
            item.add_marker(pytest.mark.xdist_group(group))
        elif "test_notebooks.py" in item.nodeid and "quick_mode" in item.nodeid:
            group = "notebooks"  # scheduled early, one notebook per work unit
        keys[item.nodeid] = (rank.get(group, len(rank)), i)
    items.sort(key=lambda item: keys[item.nodeid])


#: work units in the order they are handed out, the longest first (their worker times:
#: docs/performance.md, "Other wall times")
_SCHEDULE = (
    ("ev64_short", "float64-short"),
    ("robust_tiny_run", "robust-tiny-run"),
    ("ev64", "float64-full"),
    (None, "notebooks"),
    ("ev32", "float32-full"),
)


# ``MJX_GAIT_COMPILE_LOG=FILE``: each test's tracing, lowering and XLA compile seconds in this
# process (jax.monitoring events; CLI subprocesses not included), appended to FILE as
# "seconds trace+lower compile nodeid" when the test ends: where the suite's compile time goes
_COMPILE_LOG = os.environ.get("MJX_GAIT_COMPILE_LOG")
if _COMPILE_LOG:
    from jax import monitoring as _monitoring

    _spent = {"trace": 0.0, "compile": 0.0}
    _KINDS = {
        "/jax/core/compile/jaxpr_trace_duration": "trace",
        "/jax/core/compile/jaxpr_to_mlir_module_duration": "trace",
        "/jax/core/compile/backend_compile_duration": "compile",
    }

    def _on_duration(event, seconds, **_):
        if event in _KINDS:
            _spent[_KINDS[event]] += seconds

    _monitoring.register_event_duration_secs_listener(_on_duration)

    @pytest.hookimpl(hookwrapper=True)
    def pytest_runtest_protocol(item, nextitem):
        _spent.update(trace=0.0, compile=0.0)
        yield
        with open(_COMPILE_LOG, "a") as f:
            f.write(
                f"{_spent['trace'] + _spent['compile']:.1f} {_spent['trace']:.1f} "
                f"{_spent['compile']:.1f} {item.nodeid}\n"
            )
