"""Export a gait as the servo key-frame table a real robot plays, and read it back.

The command ``python -m mjx_gait.export --design PRESET|FILE --out FILE`` is
``mjx_gait.cli.export``; this module is the library.

A gait reaches the servos as 17 key frames, one every 0.3 s from t = 0.0 to 4.8 s
(docs/model.md, Eqs. 3–11): the 10 servo targets in degrees, rounded to the servo's 0.1°.  They are
exactly ``gait.key_poses`` of the design, so the file *is* the simulated gait.
Between key frames each servo moves at constant velocity (linear interpolation);
the target of the physics step that starts at time t is the interpolated value at
t; before the first and after the last key frame the target holds.
``keyframe_ctrl`` implements that rule; it reproduces ``gait.joint_targets``.

CSV: ``#`` comment lines (source, design, units, interpolation rule, joint sign
conventions), then a header row ``t_s,r_hip_roll_deg,...`` and one row per key
frame.  JSON: ``{"meta": {...}, "joints": [...], "frames": [[t, 10 targets], ...]}``.

The key frames are ``gait.key_poses`` run in numpy: writing and reading key
frames imports neither JAX nor MuJoCo.
"""

from __future__ import annotations

import csv
import io
import json
import os

import numpy as np

from mjx_gait import results as res
from mjx_gait.gait import (
    CONTROL_DT_S,
    CYCLE_S,
    DURATION_S,
    N_CONTROL_POINTS,
    RESOLUTION_DEG,
    SERVOS,
    key_poses,
)

FORMAT = "mjx_gait.keyframes"  #: the ``format`` entry of every key-frame file
FORMAT_VERSION = 1
FORMATS = ("csv", "json")
TIME_COLUMN = "t_s"
COLUMNS = (TIME_COLUMN, *(f"{s}_deg" for s in SERVOS))  #: CSV header row

#: What a positive angle does, per servo (docs/model.md, ``gait`` docstring).
SIGN_CONVENTIONS = {
    "r_hip_roll": "theta_1; + sways the pelvis toward the robot's right with the feet down",
    "r_hip_pitch": "theta_2; + swings the thigh forward",
    "r_knee": "theta_3; + bends the knee (never below 0)",
    "r_ankle_pitch": "theta_4; + lifts the toes",
    "r_ankle_roll": "-theta_1; + turns the foot the way + hip roll turns the leg, "
    "so -hip roll keeps the sole level",
    "l_hip_roll": "theta_1; same sense as r_hip_roll (both legs sway together)",
    "l_hip_pitch": "theta_5; + swings the thigh forward",
    "l_knee": "theta_6; + bends the knee (never below 0)",
    "l_ankle_pitch": "theta_7; + lifts the toes",
    "l_ankle_roll": "-theta_1; same sense as r_ankle_roll",
}
LIFT_NOTE = "hip pitch 30, knee 60, ankle pitch 30 deg lifts a foot with the sole level"
INTERPOLATION = (
    "each servo moves at constant velocity between key frames (linear interpolation); "
    "the target for the physics step starting at time t is the interpolated value at t; "
    "before the first and after the last key frame the target holds"
)
DESIGN_LAYOUT = (
    "rows GF_1..GF_4, columns a b c d e of GF_i(t) = a + b cos(wt) + c sin(wt) "
    f"+ d cos(2wt) + e sin(2wt) [deg], w = 2 pi / {CYCLE_S:g} s"
)


def _version() -> str:
    from mjx_gait import __version__

    return __version__


# ------------------------------------------------------------------ key frames


def keyframes(design) -> tuple[np.ndarray, np.ndarray]:
    """The key-frame table of one (4, 5) design [deg].

    Returns:
      times_s: (17,) 0.0, 0.3, ..., 4.8 [s] (each the double nearest its decimal);
      poses_deg: (17, 10) servo targets [deg] in ``SERVOS`` order: ``key_poses``
        as the decimals with one place that the files hold (``np.round(., 1)``;
        within 1 ulp of ``key_poses``, and ``keyframe_ctrl`` snaps them back to it).
    """
    times = np.round(np.arange(N_CONTROL_POINTS) * CONTROL_DT_S, 9)
    d = np.asarray(design, dtype=float)
    if d.shape != (4, 5):
        raise ValueError(f"design must be 4 x 5, got shape {d.shape}")
    poses = np.round(key_poses(d), 1) + 0.0  # + 0.0: no "-0.0" in the files
    return times, poses


def keyframe_ctrl(
    times_s,
    poses_deg,
    timestep_s: float = 0.001,
    duration_s: float = DURATION_S,
    resolution_deg: float | None = RESOLUTION_DEG,
) -> np.ndarray:
    """Actuator targets [rad] at every physics step from a key-frame table.

    The rule of the files: the servo moves at constant velocity between key
    frames; the target of physics step i (starting at t = i·timestep_s) is the
    linear interpolation at t; before the first and after the last key frame
    the target holds.  Targets are first snapped to the servo's resolution
    (``round(x / 0.1) * 0.1``, as the servo and ``gait.key_poses`` do; pass
    ``resolution_deg=None`` to play them as given).  For the table of
    ``keyframes(design)`` the result equals ``gait.joint_targets(design,
    timestep_s, duration_s)`` in float64 bit for bit.

    Args:
      times_s: (K,) strictly increasing key-frame times [s], K >= 2.
      poses_deg: (K, n) targets [deg].
      timestep_s, duration_s: physics timestep and run length [s].

    Returns:
      (round(duration_s / timestep_s), n) targets [rad].
    """
    t = np.asarray(times_s, dtype=float)
    p = np.asarray(poses_deg, dtype=float)
    if t.ndim != 1 or t.size < 2 or p.ndim != 2 or p.shape[0] != t.size:
        raise ValueError(f"need times (K,) and poses (K, n) with K >= 2, got {t.shape}, {p.shape}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(p)) and np.all(np.diff(t) > 0)):
        raise ValueError("key-frame times must be finite and strictly increasing, poses finite")
    if resolution_deg is not None:
        p = np.round(p / resolution_deg) * resolution_deg
    p = np.deg2rad(p)
    n = int(round(duration_s / timestep_s))
    n_k = t.size
    step = (t[-1] - t[0]) / (n_k - 1)
    if np.allclose(t, t[0] + step * np.arange(n_k), rtol=0.0, atol=1e-9):
        # evenly spaced: position in control intervals, as gait.joint_targets computes it
        u = np.arange(n) * (timestep_s / step)
        if t[0] != 0.0:
            u = u - t[0] / step
        k0 = np.clip(np.floor(u).astype(np.int64), 0, n_k - 2)
        frac = u - k0
    else:
        s = np.arange(n) * timestep_s
        k0 = np.clip(np.searchsorted(t, s, side="right") - 1, 0, n_k - 2)
        frac = (s - t[k0]) / (t[k0 + 1] - t[k0])
    frac = np.clip(frac, 0.0, 1.0)[:, None]  # hold before the first / after the last
    p0, p1 = p[k0], p[k0 + 1]
    return p0 + frac * (p1 - p0)


# ------------------------------------------------------------------ files


def _meta(design, source: str) -> dict:
    return {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "mjx_gait_version": _version(),
        "source": source,
        "design_deg": res.design_list(design),
        "design_layout": DESIGN_LAYOUT,
        "units": {"time": "s", "angle": "deg"},
        "resolution_deg": RESOLUTION_DEG,
        "control_interval_s": CONTROL_DT_S,
        "duration_s": DURATION_S,
        "interpolation": INTERPOLATION,
        "sign_conventions": dict(SIGN_CONVENTIONS),
        "lift_pose": LIFT_NOTE,
    }


def _num(v: float) -> str:
    return repr(float(v))  # shortest text that reads back as the same double


def format_csv(times_s, poses_deg, meta: dict) -> str:
    lines = [
        "# mjx_gait key frames (10 servo targets of a biped gait)",
        f"# format: {meta['format']} {meta['format_version']}",
        f"# mjx_gait_version: {meta['mjx_gait_version']}",
        f"# source: {meta['source']}",
        "# units: time s, angles deg",
        f"# resolution_deg: {meta['resolution_deg']:g}",
        f"# control_interval_s: {meta['control_interval_s']:g}",
        f"# duration_s: {meta['duration_s']:g}",
        f"# interpolation: {meta['interpolation']}",
        f"# design_layout: {meta['design_layout']}",
    ]
    for i, row in enumerate(meta["design_deg"]):
        lines.append(f"# design GF_{i + 1}: " + " ".join(_num(v) for v in row))
    lines.append("# sign conventions (what a positive angle does):")
    for name, text in meta["sign_conventions"].items():
        lines.append(f"#   {name}: {text}")
    lines.append(f"#   lift pose: {meta['lift_pose']}")
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(COLUMNS)
    for t, row in zip(times_s, poses_deg, strict=True):
        w.writerow([_num(t), *(f"{v:.1f}" for v in row)])
    return "\n".join(lines) + "\n" + buf.getvalue()


def format_json(times_s, poses_deg, meta: dict) -> str:
    doc = {
        "meta": meta,
        "joints": list(SERVOS),
        "frames": [
            [float(t), *(round(float(v), 1) for v in row)]
            for t, row in zip(times_s, poses_deg, strict=True)
        ],
    }
    return _dumps(doc) + "\n"


def _dumps(obj, level: int = 0) -> str:
    """JSON with one line per key and per frame (a list of numbers stays on one line)."""
    pad = " " * (level + 1)
    if isinstance(obj, dict):
        items = [f"{pad}{json.dumps(k)}: {_dumps(v, level + 1)}" for k, v in obj.items()]
    elif isinstance(obj, list) and any(isinstance(v, list | dict) for v in obj):
        items = [pad + _dumps(v, level + 1) for v in obj]
    else:
        return json.dumps(obj, allow_nan=False)
    brackets = "{}" if isinstance(obj, dict) else "[]"
    return brackets[0] + "\n" + ",\n".join(items) + "\n" + " " * level + brackets[1]


def format_from_path(path: str) -> str:
    ext = os.path.splitext(path)[1].lower().lstrip(".")
    if ext not in FORMATS:
        raise ValueError(f"cannot tell the format from {path!r}; give --format csv or json")
    return ext


def write_keyframes(path: str, design, fmt: str | None = None, source: str = "") -> None:
    """Write the key-frame table of ``design`` to ``path`` atomically.

    ``fmt``: "csv" or "json"; None takes it from the suffix of ``path``.
    ``source``: where the design came from (preset name or file), for the header.
    """
    fmt = format_from_path(path) if fmt is None else fmt
    if fmt not in FORMATS:
        raise ValueError(f"unknown format {fmt!r} (csv or json)")
    d = res.check_design(design, bounds=False)
    times, poses = keyframes(d)
    meta = _meta(d, source)
    text = (format_csv if fmt == "csv" else format_json)(times, poses, meta)
    res.write_text_atomic(path, text)


def _parse_csv(text: str, where: str):
    meta: dict = {"format_file": "csv", "sign_conventions": {}}
    design = []
    rows = []
    for line in text.splitlines():
        if line.startswith("#"):
            body = line[1:].strip()
            key, sep, value = body.partition(":")
            key, value = key.strip(), value.strip()
            if not sep or not value:
                continue
            if key.startswith("design GF_"):
                try:
                    design.append([float(v) for v in value.split()])
                except ValueError:
                    raise ValueError(f"{where}: {key} holds a value that is not a number") from None
            elif key in SERVOS and line.startswith("#   "):
                meta["sign_conventions"][key] = value
            elif key == "format":
                name, _, version = value.partition(" ")
                meta["format"] = name
                meta["format_version"] = int(version) if version.isdigit() else version
            else:
                meta[key.replace(" ", "_")] = value
        elif line.strip():
            rows.append(line)
    if not rows:
        raise ValueError(f"{where}: no header row and no key frames")
    table = list(csv.reader(rows))
    header = [h.strip() for h in table[0]]
    if tuple(header) != COLUMNS:
        raise ValueError(f"{where}: header must be {','.join(COLUMNS)}, got {','.join(header)}")
    data = []
    for n, row in enumerate(table[1:], start=1):
        if len(row) != len(COLUMNS):
            raise ValueError(f"{where}: key frame {n} has {len(row)} values, need {len(COLUMNS)}")
        try:
            data.append([float(v) for v in row])
        except ValueError:
            raise ValueError(f"{where}: key frame {n} holds a value that is not a number") from None
    if design:
        meta["design_deg"] = design
    return data, meta


def _parse_json(text: str, where: str):
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{where}: not JSON ({exc})") from None
    if not isinstance(doc, dict) or "frames" not in doc or "joints" not in doc:
        raise ValueError(f"{where}: not a key-frame document (needs 'joints' and 'frames')")
    joints = doc["joints"]
    if not isinstance(joints, list) or tuple(joints) != SERVOS:
        raise ValueError(f"{where}: joints must be {', '.join(SERVOS)} in this order")
    frames = doc["frames"]
    if not isinstance(frames, list) or not all(isinstance(f, list) for f in frames):
        raise ValueError(f"{where}: frames must be a list of [t_s, 10 targets] lists")
    for n, f in enumerate(frames, start=1):
        if len(f) != 1 + len(SERVOS):
            raise ValueError(f"{where}: key frame {n} has {len(f)} values, need {1 + len(SERVOS)}")
        if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in f):
            raise ValueError(f"{where}: key frame {n} holds a value that is not a number")
    meta = doc.get("meta", {})
    meta = dict(meta) if isinstance(meta, dict) else {}
    meta["format_file"] = "json"
    return frames, meta


def read_keyframes(path: str) -> tuple[np.ndarray, np.ndarray, dict]:
    """Read a key-frame file (CSV or JSON, told apart by its content) and validate it.

    Returns ``(times_s (K,), poses_deg (K, 10), meta)``; ``meta`` holds the
    header entries (in CSV as text, ``design_deg`` as numbers) and ``format_file``.
    Raises ``ValueError`` with a one-line reason: unreadable file, wrong joint
    names or order, wrong number of values, non-numeric or non-finite values,
    fewer than 2 key frames, times not strictly increasing.
    """
    try:
        with open(path, encoding="utf-8") as f:
            text = f.read()
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: cannot read ({type(exc).__name__}: {exc})") from None
    if text.lstrip().startswith("{"):
        data, meta = _parse_json(text, path)
    else:
        data, meta = _parse_csv(text, path)
    fmt = meta.get("format")
    if fmt is not None and fmt != FORMAT:
        raise ValueError(f"{path}: format {fmt!r}, this reader reads {FORMAT!r}")
    arr = np.asarray(data, dtype=float).reshape(-1, 1 + len(SERVOS))
    if arr.shape[0] < 2:
        raise ValueError(f"{path}: needs at least 2 key frames, got {arr.shape[0]}")
    bad = np.argwhere(~np.isfinite(arr))
    if bad.size:
        n, j = bad[0]
        raise ValueError(f"{path}: key frame {n + 1} {COLUMNS[j]} is not finite")
    times, poses = arr[:, 0], arr[:, 1:]
    steps = np.diff(times)
    if np.any(steps <= 0):
        n = int(np.argmax(steps <= 0)) + 2
        raise ValueError(f"{path}: times must increase strictly (key frame {n})")
    return times, poses, meta
