"""Traced batch programs kept on disk, so that a new process skips tracing MJX.

JAX's persistent compilation cache (``runtime.configure``) saves the XLA
*compile*, but a new process still traces the whole 4.8 s rollout (MJX's step,
``vmap``, the solver loops) before it can look the compile up: about 6–7 s on
the 2-core CPU of the benchmark, more than the compile itself once cached.
``StoredProgram`` keeps what tracing produced, as a ``jax.export`` artifact,
in ``<compilation cache dir>/mjx_gait-programs/``; a later process with the
same key deserialises it (well under a second) and only compiles, which the
persistent cache then answers.

The key is a SHA-256 over everything that decides the program: this package's
source files and its data files (the MJCF and the restitution calibration
table, wherever ``data.data_dir`` finds them), the versions of jax, jaxlib,
mujoco and mujoco-mjx, the model's bytes (``mj_saveModel``), the evaluator's settings
(dtype, horizon, trajectory, chunk, solver tangents, parameters), the devices,
the arguments' shapes, dtypes and shardings, and whether ``jax_enable_x64`` is
on.  Anything the key cannot see is never stored: evaluators built with
``Evaluator.from_rollout``, parameters other than the package's own
(``FRICTION``, ``RESTITUTION``, ``SERVO_GAIN``), several processes
(``jax.distributed``), tracer arguments (a call from inside your own ``jit``),
a process that has not set a compilation cache folder (library use without
``runtime.configure``), or one without the ``flatbuffers`` package that
serialisation needs.  Those trace as before.

A stored file that cannot be read is traced again and rewritten; files are
written atomically (temporary file, then rename).  Delete the folder to
start over; ``MJX_GAIT_STORE_PROGRAMS=0`` switches storing off.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.metadata
import importlib.util
import os
import tempfile
from pathlib import Path

from mjx_gait import _gl  # noqa: F401  (before mujoco: it picks the GL backend)

# isort: split
import jax
import mujoco
import numpy as np

from mjx_gait import data as data_lib

SUBDIR = "mjx_gait-programs"
ENV_SWITCH = "MJX_GAIT_STORE_PROGRAMS"  #: "0" = never store or load traced programs
_PACKAGE_DIR = Path(__file__).resolve().parent
_registered = False


def _register_outputs() -> None:
    """Let ``jax.export`` serialise the package's output pytrees (once)."""
    global _registered
    if not _registered:
        from mjx_gait.rollout import Outcome

        jax.export.register_namedtuple_serialization(Outcome, serialized_name="mjx_gait.Outcome")
        _registered = True


DATA_SUFFIXES = (".xml", ".json")  #: data files (MJCF, calibration tables) in the key


@functools.cache
def source_fingerprint() -> str:
    """Hash of this package's code and data and of the libraries it traces through.

    Data: every .xml and .json file of ``data_lib.data_dir()`` (the bundled MJCF and
    the restitution calibration table that ``floor.solref`` bakes into programs),
    which in a source checkout is the ``xml/`` beside the package, not inside it."""
    h = hashlib.sha256()
    for p in _files(_PACKAGE_DIR, (".py", *DATA_SUFFIXES)):
        h.update(str(p.relative_to(_PACKAGE_DIR)).encode())
        h.update(p.read_bytes())
    try:
        data = data_lib.data_dir().resolve()
    except FileNotFoundError:
        h.update(b"data=none")
    else:
        for p in _files(data, DATA_SUFFIXES):
            h.update(f"data/{p.relative_to(data)}".encode())
            h.update(p.read_bytes())
    for dist in ("jax", "jaxlib", "mujoco", "mujoco-mjx", "flatbuffers"):
        try:
            h.update(f"{dist}={importlib.metadata.version(dist)}".encode())
        except importlib.metadata.PackageNotFoundError:
            h.update(f"{dist}=none".encode())
    return h.hexdigest()


def _files(folder: Path, suffixes) -> list[Path]:
    return sorted(
        p
        for p in folder.rglob("*")
        if p.is_file() and p.suffix in suffixes and "__pycache__" not in p.parts
    )


def model_fingerprint(m: mujoco.MjModel) -> str:
    buf = np.zeros(mujoco.mj_sizeModel(m), np.uint8)
    mujoco.mj_saveModel(m, None, buf)
    return hashlib.sha256(buf.tobytes()).hexdigest()


@functools.cache
def _can_serialise() -> bool:
    return importlib.util.find_spec("flatbuffers") is not None


def store_dir() -> Path | None:
    """The folder for stored programs, or None when storing is off (checked per call)."""
    if os.environ.get(ENV_SWITCH, "1") == "0" or not _can_serialise():
        return None
    cache = jax.config.jax_compilation_cache_dir
    return Path(cache) / SUBDIR if cache else None


def _signature(args) -> tuple:
    return tuple((tuple(a.shape), str(a.dtype), str(getattr(a, "sharding", None))) for a in args)


class StoredProgram:
    """A jitted batch map that is traced once per key and argument signature.

    Call it like the jitted function.  ``key`` (a string) names everything about
    the program except the arguments; ``None`` means "never store" (plain jit).
    """

    def __init__(self, jitted, key: str | None, sharding=None):
        self.jitted = jitted
        self.key = key
        self.sharding = sharding  # every argument is put so before an exported call
        self._loaded = {}  # signature -> jitted call of the exported program
        self.traced = 0  # programs traced in this process (0 = all loaded from disk)

    def _usable(self, args) -> bool:
        return (
            self.key is not None
            and store_dir() is not None
            and not any(isinstance(a, jax.core.Tracer) for a in args)
        )

    def _program(self, args):
        sig = _signature(args)
        fn = self._loaded.get(sig)
        if fn is not None:
            return fn
        _register_outputs()
        # x64 changes the integer and index types inside a trace, not only the arguments'
        x64 = bool(jax.config.jax_enable_x64)
        name = hashlib.sha256(repr((source_fingerprint(), self.key, sig, x64)).encode()).hexdigest()
        path = store_dir() / f"{name}.jaxexport"
        exp = None
        if path.exists():
            try:
                exp = jax.export.deserialize(bytearray(path.read_bytes()))
            except Exception:  # a torn or foreign file: trace again and overwrite
                exp = None
        if exp is None:
            exp = jax.export.export(self.jitted)(*args)
            self.traced += 1
            _write_atomic(path, exp.serialize())
        fn = jax.jit(exp.call)
        self._loaded[sig] = fn
        return fn

    def _put(self, args):
        if self.sharding is None:
            return args
        return tuple(jax.device_put(a, self.sharding) for a in args)

    def __call__(self, *args):
        if not self._usable(args):
            return self.jitted(*args)
        args = self._put(args)
        return self._program(args)(*args)

    def lower(self, *args):
        """``jax.jit(...).lower`` of the program these arguments would run."""
        if not self._usable(args):
            return self.jitted.lower(*args)
        args = self._put(args)
        return self._program(args).lower(*args)

    def _cache_size(self) -> int:
        """Compiled programs held (``jax.jit``'s count, plus the loaded ones)."""
        return self.jitted._cache_size() + sum(f._cache_size() for f in self._loaded.values())


def _write_atomic(path: Path, data: bytes) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=".jaxexport")
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(data)
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
    except OSError:  # a read-only or full cache folder only costs the next process a trace
        pass
