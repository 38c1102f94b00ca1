"""Design files and results files: reading designs back, writing results atomically."""

from __future__ import annotations

import importlib.metadata
import json
import math
import os
import tempfile

import numpy as np

from mjx_gait.gait import (  # COEFFS, FIXED_ZERO, fixed_zero_error: Eq. 22 lives in gait
    COEFFS,
    FIXED_ZERO,
    LOWER,
    PRESETS,
    UPPER,
    fixed_zero_error,
)

SCHEMA_VERSION = 1  #: version of the results.json layout
#: ``meta.format`` of an exported key-frame file (``mjx_gait.export.FORMAT``; not imported
#: from there: ``export`` imports this module)
KEYFRAMES_FORMAT = "mjx_gait.keyframes"


def _dist_version(name: str) -> str:
    try:
        return importlib.metadata.version(name)
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def versions() -> dict:
    """Installed versions of mjx_gait, mujoco and jax (from the package metadata:
    nothing is imported)."""
    return {name: _dist_version(name) for name in ("mjx_gait", "mujoco", "jax")}


def check_design(design, where: str = "design", bounds: bool = True) -> np.ndarray:
    """Validate one (4, 5) design [deg]: shape, finite, b_1 = d_1 = e_1 = 0 (Eq. 22)
    and, with ``bounds``, inside Eqs. 23–26 (naming the entry).

    Returns a float copy: b_1, d_1, e_1 within 1e-9 deg of 0 set to 0 exactly and,
    with ``bounds``, every entry clipped to its bounds (the same 1e-9 deg tolerance)."""
    try:
        d = np.asarray(design, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{where}: not a 4 x 5 array of numbers") from None
    if d.shape != (4, 5):
        raise ValueError(f"{where}: must be 4 x 5 (GF_1..GF_4 x a..e), got shape {d.shape}")
    bad = np.argwhere(~np.isfinite(d))
    if bad.size:
        i, j = bad[0]
        raise ValueError(f"{where}: GF_{i + 1} {COEFFS[j]}_{i + 1} is not finite")
    msg = fixed_zero_error(d, f"{where}:")
    if msg is not None:
        raise ValueError(msg)
    d = d.copy()
    for i, j in FIXED_ZERO:
        d[i, j] = 0.0
    if bounds:
        for i in range(4):
            for j in range(5):
                if not (LOWER[i, j] - 1e-9 <= d[i, j] <= UPPER[i, j] + 1e-9):
                    raise ValueError(
                        f"{where}: GF_{i + 1} {COEFFS[j]}_{i + 1} = {d[i, j]:g} outside its "
                        f"bounds [{LOWER[i, j]:g}, {UPPER[i, j]:g}] deg (Eqs. 23-26)"
                    )
        d = np.clip(d, LOWER, UPPER)
    return d


def read_design(spec: str, bounds: bool = True) -> np.ndarray:
    """The design of a preset name or a JSON file (``read_design_from`` without its source)."""
    return read_design_from(spec, bounds=bounds)[0]


def read_design_from(spec: str, bounds: bool = True) -> tuple[np.ndarray, str]:
    """A design [deg] and a short text saying where it came from.

    ``spec`` is a preset name (``gait.PRESETS``) or a JSON file holding: a 4 x 5
    list; ``{"design": ...}``; a results file of ``python -m mjx_gait.sa`` (its
    best design); a results file of ``python -m mjx_gait.robust`` (the robust
    best if it is feasible, else the deterministic best, also when the robust
    stage was skipped); or a key-frame file of ``python -m mjx_gait.export
    --format json`` (the design in its ``meta.design_deg``).  ``bounds``: check
    Eqs. 23–26 (Eq. 22 is always checked).

    Returns ``(design (4, 5), source)``, ``source`` e.g. ``"preset mjx-ro0"`` or
    ``"FILE: deterministic best (the robust best is not feasible)"``.
    """
    if spec in PRESETS:
        return np.array(PRESETS[spec], dtype=float), f"preset {spec}"
    if not os.path.exists(spec):
        raise ValueError(f"unknown preset or missing file {spec!r} (presets: {', '.join(PRESETS)})")
    try:
        with open(spec) as f:
            data = json.load(f)
    except (OSError, json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{spec}: cannot read a design ({type(exc).__name__}: {exc})") from None
    design, what = _pick_design(data, spec)
    return check_design(design, where=spec, bounds=bounds), f"{spec}: {what}"


def _best_design(section, where: str, what: str = "best design") -> dict:
    """``section["best"]``, which must hold a design (one-line error naming ``what``)."""
    best = section.get("best") if isinstance(section, dict) else None
    if not isinstance(best, dict) or "design" not in best:
        raise ValueError(f"{where}: no {what}")
    return best


def _pick_design(data, where: str):
    """(design, what it is) of a parsed design file (see ``read_design_from``)."""
    if not isinstance(data, dict):
        return data, "design"
    if "schema_version" in data:
        check_results(data, where)
    if data.get("kind") == "robust" or "deterministic" in data:
        _best_design(data.get("deterministic"), where, "deterministic best design")
        rob = data.get("robust")
        if rob is not None:
            _best_design(rob, where, "robust best design")
        best, what = delivered(data["deterministic"], rob)
        return best["design"], what
    meta = data.get("meta")
    if isinstance(meta, dict) and meta.get("format") == KEYFRAMES_FORMAT:
        if "design_deg" not in meta:
            raise ValueError(f"{where}: key-frame file without meta.design_deg")
        return meta["design_deg"], "key frames"
    if "best" in data:
        return _best_design(data, where)["design"], "best"
    if "design" in data:
        return data["design"], "design"
    raise ValueError(f"{where}: no 'design' or 'best.design' entry")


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
    section = doc if kind == "sa" else doc["deterministic"]
    best = section.get("best") if isinstance(section, dict) else None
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
    it over ``path``, then fsync the folder: readers (and a crash) see the old file or
    the whole new one.  The file gets mode 0666 & ~umask, as ``open`` would give it.
    On any error the temporary file is removed and the old file kept."""
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", dir=folder)  # mode 0600 whatever the umask
    try:
        with os.fdopen(fd, "wb" if binary else "w") as f:
            write(f)
            f.flush()
            _chmod(f.fileno(), tmp, 0o666 & ~_umask())
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    _fsync_dir(folder)


def _umask() -> int:
    """The process umask, read without changing it where Linux tells it
    (``/proc/self/status``); elsewhere set and restored at once."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _chmod(fd: int, path: str, mode: int) -> None:
    if hasattr(os, "fchmod"):
        os.fchmod(fd, mode)
    else:  # Windows: only the read-only bit means anything
        os.chmod(path, mode)


def _fsync_dir(folder: str) -> None:
    """fsync a folder so that a rename in it survives a crash (where the OS can)."""
    try:
        dfd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(dfd)
    except OSError:  # e.g. Windows, some network file systems
        pass
    finally:
        os.close(dfd)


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
    their σ as sigma_y_d, ..., and a sampled estimate's feasible_fraction,
    feasible_lower, standing_fraction and floors) as plain JSON numbers; an infinite
    σ becomes null."""
    d = {k: round(float(o[k]), 4) for k in ("y_d", "x_d", "r_d", "z_h")}
    d["n_s"] = int(o["n_s"])
    for k in ("sigma_y_d", "sigma_x_d", "sigma_r_d", "sigma_z_h", "feasible_fraction",
              "feasible_lower", "standing_fraction"):  # fmt: skip
        if k in o:
            v = float(o[k])
            d[k] = round(v, 4) if math.isfinite(v) else None
    if "floors" in o:
        d["floors"] = int(o["floors"])
    return d


def design_list(design) -> list:
    return [[round(float(v), 6) for v in row] for row in np.asarray(design)]


def robust_feasible_best(doc) -> dict | None:
    """The robust stage's best entry of a robust results document when that stage found a
    robust-feasible design; None otherwise (no robust stage, or nothing feasible)."""
    rob = doc.get("robust")
    return rob["best"] if rob and rob["best"]["feasible"] else None


def validated_designs(doc: dict) -> dict:
    """The designs the validation compares (name -> (4, 5) list [deg]): the deterministic
    best, and the robust best where ``robust_feasible_best`` gives one; where a robust
    stage ran and found nothing robust-feasible, its best by F as ``robust_best`` (unless it
    is the deterministic design), so that the run still says on fresh samples how far the
    search got (the delivered design, ``final_best``, is then the one of the two
    that ``deliver`` chose on samples of its own)."""
    rob = robust_feasible_best(doc)
    det = {"deterministic": doc["deterministic"]["best"]["design"]}
    if rob is not None:
        return {**det, "robust": rob["design"]}
    stage = (doc.get("robust") or {}).get("best") or {}
    if stage.get("design") is not None and stage["design"] != det["deterministic"]:
        return {**det, "robust_best": stage["design"]}
    return det


def delivered(det: dict, rob: dict | None) -> tuple[dict, str]:
    """The rule of what a robust run delivers, on its ``deterministic`` and ``robust``
    sections → (that ``best`` entry: design, outcome, feasible, ...; what it is, in words):
    the robust best if it is robust-feasible; else the one the delivery check chose
    (``robust.delivery``, docs/robust.md "The delivered design": feasible on more of the
    check's samples, then the faster); else (no check recorded) the deterministic best.  The
    one home of this rule: ``final_best`` and the design files (``read_design_from``) call
    it."""
    if rob is None:
        return det["best"], "deterministic best (no robust stage)"
    if rob["best"].get("feasible") is True:
        return rob["best"], "robust best (feasible)"
    check = rob.get("delivery")
    if not check:  # a run before the check, or one with delivery_samples 0
        return det["best"], "deterministic best (the robust best is not feasible)"
    figs = {k: v["feasible_fraction"] for k, v in check["designs"].items()}
    if check["delivered"] == "robust_best":
        return rob["best"], (
            f"robust best (not robust-feasible; delivered: feasible on "
            f"{figs['robust_best']:.3f} of the check's samples, the "
            f"deterministic {figs['deterministic']:.3f})"
        )
    return det["best"], (
        f"deterministic best (the robust best is not feasible; delivered: "
        f"feasible on {figs['deterministic']:.3f} of the check's samples, the "
        f"robust best {figs['robust_best']:.3f})"
    )


def final_best(doc) -> dict:
    """The design a robust run delivers (``delivered``'s rule; its ``best`` entry: design,
    outcome, feasible, ...).  The command, the validation, the figures and the reports call
    it."""
    return delivered(doc["deterministic"], doc.get("robust"))[0]
