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
FORMAT = 1  #: checkpoint layout version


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
