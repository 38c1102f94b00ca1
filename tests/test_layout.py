"""The package's shape: a lazy face, no import loops, no private names across
modules, library modules free of commands, one Eqs. 3–11 for numpy and JAX."""

import ast
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import mjx_gait as mg
from mjx_gait import gait

PACKAGE = Path(mg.__file__).parent
COMMANDS = ("mjx_gait.cli", "mjx_gait.sa", "mjx_gait.calibrate", "mjx_gait.sensitivity")


def _module_name(path: Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _modules() -> dict:
    return {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _imports(path: Path, modules: dict) -> list[tuple[str, str | None]]:
    """(module imported, name taken from it or None) for every import in ``path``,
    at any depth (function-level imports count)."""
    me = _module_name(path)
    is_pkg = path.name == "__init__.py"
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out += [(a.name, None) for a in node.names if a.name.startswith("mjx_gait")]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                pkg = me if is_pkg else me.rpartition(".")[0]
                for _ in range(node.level - 1):
                    pkg = pkg.rpartition(".")[0]
                base = f"{pkg}.{base}".strip(".")
            if not base.startswith("mjx_gait"):
                continue
            for a in node.names:
                sub = f"{base}.{a.name}"
                out.append((sub, None) if sub in modules else (base, a.name))
    return out


def _graph() -> dict:
    modules = _modules()
    return {m: {t for t, _ in _imports(p, modules) if t in modules and t != m}
            for m, p in modules.items()}  # fmt: skip


def test_no_module_imports_a_module_that_imports_it_back():
    graph = _graph()
    loops = []

    def reach(start):
        seen, todo = set(), list(graph[start])
        while todo:
            m = todo.pop()
            if m not in seen:
                seen.add(m)
                todo += graph.get(m, ())
        return seen

    for m in graph:
        if m in reach(m):
            loops.append(m)
    assert loops == [], f"modules on an import loop: {loops}"
    print({m: sorted(v) for m, v in graph.items() if v})


def test_no_module_imports_another_modules_private_name():
    modules = _modules()
    bad = []
    for m, p in modules.items():
        for target, name in _imports(p, modules):
            private = name is not None and name.startswith("_") and not name.endswith("__")
            if private and target != m:
                bad.append(f"{m}: {target}.{name}")
    assert bad == []


def test_library_modules_import_no_command_argparse_or_sys_exit():
    modules = _modules()
    bad = []
    for m, p in modules.items():
        if m.startswith(COMMANDS) or m.endswith(".__main__"):
            continue
        src = p.read_text()
        for target, _ in _imports(p, modules):
            if target.startswith(COMMANDS):
                bad.append(f"{m} imports {target}")
        if "argparse" in src:
            bad.append(f"{m} uses argparse")
        if "sys.exit" in src:
            bad.append(f"{m} calls sys.exit")
    assert bad == []


def _fresh(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)  # fmt: skip


def test_import_mjx_gait_imports_neither_jax_nor_mujoco():
    proc = _fresh(
        "import sys, mjx_gait as mg\n"
        "print('jax' in sys.modules, 'mujoco' in sys.modules)\n"
        "mg.PRESETS, mg.key_poses\n"
        "print('jax' in sys.modules, 'mujoco' in sys.modules)\n"
        "mg.load_model\n"
        "print('mujoco' in sys.modules)\n"
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["False", "False", "False", "False", "True"]


def test_the_c_engines_import_no_jax():
    """``engine_c`` and ``reference`` take the rules from the JAX-free ``outcome``, the
    parameters from ``params`` and the checks from ``inputs``: no JAX, no MJX patching."""
    proc = _fresh(
        "import sys\nimport mjx_gait.engine_c, mjx_gait.reference, mjx_gait.params\n"
        "jaxy = ('jax', 'jax.', 'jaxlib', 'mujoco.mjx')\n"
        "print(sorted(m for m in sys.modules if m.startswith(jaxy)))\n"
        "print('mujoco' in sys.modules)\n"
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["[]", "True"]


def test_lazy_face_names_resolve_and_unknown_names_fail():
    for name in mg.__all__:
        assert getattr(mg, name) is not None
    assert set(mg.__all__) <= set(dir(mg))
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        mg.nope  # noqa: B018


def test_a_refused_argument_answers_in_one_line_without_importing_jax_or_mujoco():
    """The refusal comes before JAX and MuJoCo load (what makes it fast; its wall time
    is measured by ``benchmarks/startup.py``, not asserted here)."""
    proc = subprocess.run([sys.executable, "-X", "importtime", "-m", "mjx_gait.sa",
                           "--iterations", "0"], capture_output=True, text=True,
                          timeout=60)  # fmt: skip
    lines = [ln for ln in proc.stderr.splitlines() if not ln.startswith("import time:")]
    assert proc.returncode == 2 and lines == [
        "python -m mjx_gait.sa: error: argument --iterations: must be > 0, got 0"
    ], proc.stderr
    imported = {ln.split("|")[-1].strip() for ln in proc.stderr.splitlines()
                if ln.startswith("import time:")}  # fmt: skip
    assert "jax" not in imported and "mujoco" not in imported


def test_export_runs_without_jax(tmp_path):
    out = tmp_path / "ro0.json"
    proc = _fresh(
        "import sys\nfrom mjx_gait.cli import export\n"
        f"rc = export.main(['--design', 'mjx-ro0', '--out', {str(out)!r}])\n"
        "print(rc, 'jax' in sys.modules, 'mujoco' in sys.modules)\n"
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split()[-3:] == ["0", "False", "False"] and out.exists()


def test_help_lists_the_presets():
    for module in ("sa", "robust", "export", "video"):
        proc = subprocess.run([sys.executable, "-m", f"mjx_gait.{module}", "--help"],
                              capture_output=True, text=True, timeout=60)  # fmt: skip
        assert proc.returncode == 0, proc.stderr
        text = "".join(proc.stdout.split())  # argparse may wrap a name at its hyphen
        assert all(name in text for name in mg.PRESETS), (module, proc.stdout)


def test_key_poses_runs_in_numpy_and_in_jax_alike():
    import jax
    import jax.numpy as jnp

    rng = np.random.default_rng(0)
    designs = gait.LOWER + rng.random((20, 4, 5)) * (gait.UPPER - gait.LOWER)
    designs[3, 2, 1] = -40.0  # a knee command below 0: clamped (Eqs. 10-11)
    host = gait.key_poses(designs)
    assert type(host) is np.ndarray and host.dtype == np.float64 and host.shape == (20, 17, 10)
    with jax.enable_x64(True):
        dev = gait.key_poses(jnp.asarray(designs, jnp.float64))
        traced = jax.jit(gait.key_poses)(jnp.asarray(designs, jnp.float64))
        assert isinstance(dev, jax.Array) and dev.dtype == jnp.float64
        np.testing.assert_array_equal(np.asarray(dev), host)  # bit for bit
        np.testing.assert_array_equal(np.asarray(traced), host)
    assert np.all(host[:, :, [2, 7]] >= 0)
    one = gait.key_poses(designs[0].tolist())  # a nested list is numpy input too
    np.testing.assert_array_equal(one, host[0])


def test_the_code_passes_ruff_check_and_ruff_format():
    """``ruff check`` and ``ruff format --check`` over the repository (pyproject's
    settings; ruff is a test dependency): a lint or layout slip fails the suite."""
    root = PACKAGE.parent
    for cmd in (["check", "."], ["format", "--check", "."]):
        proc = subprocess.run([sys.executable, "-m", "ruff", *cmd], cwd=root,
                              capture_output=True, text=True)  # fmt: skip
        assert proc.returncode == 0, f"ruff {' '.join(cmd)}:\n{proc.stdout[-3000:]}{proc.stderr}"
