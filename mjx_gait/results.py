"""Design files and results files: reading designs back, writing results atomically."""

from __future__ import annotations

import json
import math
import os
import tempfile

import numpy as np

from mjx_gait.gait import LOWER, PRESETS, UPPER

SCHEMA_VERSION = 1  #: version of the results.json layout
COEFFS = "abcde"


def versions() -> dict:
    import jax
    import mujoco

    from mjx_gait import __version__

    return {"mjx_gait": __version__, "mujoco": mujoco.__version__, "jax": jax.__version__}


def check_design(design, where: str = "design", bounds: bool = True) -> np.ndarray:
    """Validate one (4, 5) design [deg]: shape, finite, inside Eqs. 23–26 (naming the entry)."""
    try:
        d = np.asarray(design, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{where}: not a 4 x 5 array of numbers") from None
    if d.shape != (4, 5):
        raise ValueError(f"{where}: must be 4 x 5 (GF_1..GF_4 x a..e), got shape {d.shape}")
    for i in range(4):
        for j in range(5):
            name = f"GF_{i + 1} {COEFFS[j]}_{i + 1}"
            if not math.isfinite(d[i, j]):
                raise ValueError(f"{where}: {name} is not finite")
            if bounds and not (LOWER[i, j] - 1e-9 <= d[i, j] <= UPPER[i, j] + 1e-9):
                raise ValueError(
                    f"{where}: {name} = {d[i, j]:g} outside its bounds "
                    f"[{LOWER[i, j]:g}, {UPPER[i, j]:g}] (Eqs. 23-26)"
                )
    return np.clip(d, LOWER, UPPER) if bounds else d


def read_design(spec: str, bounds: bool = True) -> np.ndarray:
    """A preset name or a JSON file: a 4 x 5 list, ``{"design": ...}``, or a results
    file of ``python -m mjx_gait.sa`` / ``.robust`` (its best design; for a robust
    run the robust one)."""
    if spec in PRESETS:
        return np.array(PRESETS[spec], dtype=float)
    if not os.path.exists(spec):
        raise ValueError(f"unknown preset or missing file {spec!r} (presets: {', '.join(PRESETS)})")
    try:
        with open(spec) as f:
            data = json.load(f)
    except (OSError, json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{spec}: cannot read a design ({type(exc).__name__}: {exc})") from None
    if isinstance(data, dict) and "schema_version" in data:
        check_results(data, spec)
    if isinstance(data, dict):
        for path in (("robust", "best", "design"), ("best", "design"), ("design",)):
            node = data
            for key in path:
                node = node.get(key) if isinstance(node, dict) else None
            if node is not None:
                data = node
                break
        else:
            raise ValueError(f"{spec}: no 'design' or 'best.design' entry")
    return check_design(data, where=spec, bounds=bounds)


_REQUIRED = {
    "sa": ("config", "seed", "versions", "history", "best"),
    "robust": ("config", "seed", "versions", "deterministic", "robust", "validation"),
}


def check_results(doc, where: str = "results") -> dict:
    """Validate a results document: schema version, kind and required sections."""
    if not isinstance(doc, dict):
        raise ValueError(f"{where}: not a results document (a JSON object)")
    v = doc.get("schema_version")
    if v != SCHEMA_VERSION:
        raise ValueError(
            f"{where}: results schema version {v!r}, this mjx_gait reads {SCHEMA_VERSION}"
        )
    kind = doc.get("kind")
    if kind not in _REQUIRED:
        raise ValueError(f"{where}: unknown results kind {kind!r} (sa or robust)")
    missing = [k for k in _REQUIRED[kind] if k not in doc]
    if missing:
        raise ValueError(f"{where}: incomplete {kind} results, missing {', '.join(missing)}")
    best = doc["best"] if kind == "sa" else doc["deterministic"].get("best")
    if not isinstance(best, dict) or "design" not in best:
        raise ValueError(f"{where}: no best design")
    return doc


def load_results(path: str) -> dict:
    """Read and validate a ``results.json`` of ``python -m mjx_gait.sa`` / ``.robust``."""
    try:
        with open(path) as f:
            doc = json.load(f)
    except (OSError, json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: cannot read results ({type(exc).__name__}: {exc})") from None
    return check_results(doc, path)


def finite_json(obj):
    """``obj`` with every non-finite float replaced by None (JSON null): results never
    hold NaN or inf (an infinite σ of a fallen design is written as null)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: finite_json(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [finite_json(v) for v in obj]
    if isinstance(obj, np.generic):
        return finite_json(obj.item())
    return obj


def write_json_atomic(path: str, obj) -> None:
    """Write JSON so that ``path`` is either the old file or the complete new one:
    temporary file in the same folder, fsync, rename.  Non-finite floats become null."""
    text = json.dumps(finite_json(obj), indent=1, allow_nan=False) + "\n"
    write_text_atomic(path, text)


def write_text_atomic(path: str, text: str) -> None:
    write_atomic(path, lambda f: f.write(text))


def write_atomic(path: str, write, binary: bool = False) -> None:
    """Call ``write(f)`` on a temporary file in ``path``'s folder, fsync it and rename
    it over ``path``: readers (and a crash) see the old file or the whole new one.
    On any error the temporary file is removed and the old file kept."""
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", dir=folder)
    try:
        with os.fdopen(fd, "wb" if binary else "w") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def check_out_dir(path: str) -> str:
    """Create ``path`` if needed and make sure we can write there (one-line error if not)."""
    try:
        os.makedirs(path, exist_ok=True)
        probe = tempfile.NamedTemporaryFile(dir=path, prefix=".probe-", delete=True)
        probe.close()
    except OSError as exc:
        raise ValueError(f"cannot write to output folder {path!r}: {exc.strerror or exc}") from None
    return path


def outcome_dict(o) -> dict:
    """One outcome (a mapping of y_d, x_d, r_d, z_h, n_s scalars, and optionally
    their σ as sigma_y_d, ...) as plain JSON numbers; an infinite σ becomes null."""
    d = {k: round(float(o[k]), 4) for k in ("y_d", "x_d", "r_d", "z_h")}
    d["n_s"] = int(o["n_s"])
    for k in ("sigma_y_d", "sigma_x_d", "sigma_r_d", "sigma_z_h"):
        if k in o:
            v = float(o[k])
            d[k] = round(v, 4) if math.isfinite(v) else None
    return d


def design_list(design) -> list:
    return [[round(float(v), 6) for v in row] for row in np.asarray(design)]
