"""Checkpoints of annealing runs: the whole state, written atomically, read back exactly.

A checkpoint is one ``.npz`` file: the optimizer state's arrays (exact float32
bits), the PRNG key's data, and a JSON document with everything else (the
run's config, the iteration reached, the history, the bests so far, and for
the robust pipeline the finished deterministic stage).  It is written to a
temporary file in the same folder, fsynced and renamed over the old one, so a
kill at any moment leaves either the previous checkpoint or the new one.
"""

from __future__ import annotations

import json
import os

import numpy as np

from mjx_gait.results import write_atomic

FILENAME = "checkpoint.npz"
#: checkpoint layout version.  2: every kernel state has a ``bests`` part (arrays
#: ``state.bests.best_value`` ...), a snapshot may carry ``extension`` (the rounds of
#: ``search.run_until_feasible``) and a history may hold event rows
FORMAT = 2


def save(path: str, meta: dict, arrays: dict) -> None:
    """Write ``meta`` (JSON-able) and ``arrays`` (name -> numpy) to ``path`` atomically."""
    payload = {f"a.{k}": np.asarray(v) for k, v in arrays.items()}
    payload["meta"] = np.array(json.dumps(dict(meta, format=FORMAT), allow_nan=True))
    write_atomic(path, lambda f: np.savez(f, **payload), binary=True)


def load(path: str) -> tuple[dict, dict]:
    """``(meta, arrays)`` of a checkpoint; ``ValueError`` (one line) if unreadable."""
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            arrays = {k[2:]: z[k] for k in z.files if k.startswith("a.")}
    except FileNotFoundError:
        raise ValueError(f"no checkpoint to resume in {os.path.dirname(path) or '.'}") from None
    except (OSError, ValueError, KeyError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: unreadable checkpoint ({type(exc).__name__})") from None
    if meta.get("format") != FORMAT:
        raise ValueError(f"{path}: checkpoint format {meta.get('format')} (expected {FORMAT})")
    return meta, arrays


def config_differences(saved: dict, now: dict, ignore=("resume",)) -> list[str]:
    """Human-readable ``key: saved -> now`` for every setting that differs."""
    out = []
    for k in sorted(set(saved) | set(now)):
        if k in ignore:
            continue
        a, b = saved.get(k, "<unset>"), now.get(k, "<unset>")
        if _norm(a) != _norm(b):
            out.append(f"{k}: {a!r} -> {b!r}")
    return out


def _norm(v):
    return json.loads(json.dumps(v))  # tuples vs lists, numpy scalars vs floats


# ------------------------------------------------------------ run snapshots (search.run)


def state_arrays(state, prefix: str = "") -> dict:
    """A kernel state (a NamedTuple, possibly nested) as ``{dotted name: numpy array}``."""
    out = {}
    for f in state._fields:
        v = getattr(state, f)
        if hasattr(v, "_fields"):
            out.update(state_arrays(v, f"{prefix}{f}."))
        else:
            out[prefix + f] = np.asarray(v)
    return out


def state_from(template, arrays: dict, prefix: str = "", what: str = "kernel"):
    """``template`` (a kernel state) with every array taken from ``arrays``
    (``state_arrays``' names), in the template's dtypes; ``ValueError`` (one line)
    naming the missing ones."""
    import jax.numpy as jnp

    missing = [n for n in state_arrays(template) if n not in arrays]
    if missing:
        raise ValueError(
            f"the checkpoint has no {', '.join(missing)} in its {what} state "
            "(written by another mjx_gait): it cannot be resumed by this one"
        )

    def build(t, pre):
        fields = {}
        for f in t._fields:
            v = getattr(t, f)
            if hasattr(v, "_fields"):
                fields[f] = build(v, f"{pre}{f}.")
            else:
                fields[f] = jnp.asarray(arrays[pre + f], v.dtype)
        return t._replace(**fields)

    return build(template, prefix)


def save_snapshot(path: str, snap: dict, meta: dict) -> None:
    """Write a ``search.run`` snapshot plus ``meta`` (config, stage, ...) as a checkpoint."""
    arrays = {f"state.{f}": v for f, v in snap["state"].items()}
    arrays["key"] = snap["key"]
    rest = {k: v for k, v in snap.items() if k not in ("state", "key")}
    save(path, dict(meta, snapshot=rest), arrays)


def snapshot_from(meta: dict, arrays: dict) -> dict:
    """The ``search.run(resume=...)`` snapshot of a loaded checkpoint."""
    snap = dict(meta["snapshot"])
    snap["state"] = {k[6:]: v for k, v in arrays.items() if k.startswith("state.")}
    snap["key"] = arrays["key"]
    return snap
