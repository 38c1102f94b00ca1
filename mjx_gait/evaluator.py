"""The batched, sharded evaluator: many designs × many floors as one jitted call.

``make_evaluator()`` returns an ``Evaluator``; calling it with designs
(B, 4, 5) [deg] and floors ``env`` [(friction, restitution)] returns an
``Outcome`` whose leaves are shaped (B,) or (B, P):

==================  ==========================================  ===========
env shape           meaning                                     leaves
==================  ==========================================  ===========
(2,)                one floor for every design                  (B,)
(B, 2)              floor b for design b                        (B,)
(B, P, 2)           P floors for each design                    (B, P)
(1, P, 2)           the same P floors for every design          (B, P)
                    (common random numbers)
==================  ==========================================  ===========

With further uncertain parameters (``make_evaluator(params=...)``, see
``params.Parameter``) the last axis holds one value per parameter instead of 2.

Internally the B·P (design, floor) pairs are flattened into one batch,
padded to a multiple of the device count, vmapped, and split over all local
devices with ``jax.shard_map`` (one shard per CPU core when entry points call
``mjx_gait.runtime.configure``; one per GPU where there are GPUs).  The
jitted program is compiled once per padded batch size.

On each device the shard is run ``chunk`` rollouts at a time (``jax.lax.map``
with ``batch_size``: a vmap over ``chunk`` lanes inside a scan over chunks), so
memory stays bounded (XLA temporaries 1.5 MiB at any batch) and wide batches
do not slow down per rollout.  On CPU a vmap wider than a few dozen lanes
gets *slower* per lane (the working set of one MJX step leaves the cache), so the CPU default is
``CPU_CHUNK``; on GPUs and TPUs the default is no chunking (docs/performance.md, "Levers
that worked"; docs/api.md, "Options of make_evaluator").
"""

from __future__ import annotations

import math
import os
import sys
import warnings

from mjx_gait import _gl  # noqa: F401  (before mujoco: it picks the GL backend)

# isort: split
import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from mjx_gait import engine as engine_lib
from mjx_gait import params as params_lib
from mjx_gait import programs
from mjx_gait.engine import ParamsMixin
from mjx_gait.inputs import check_designs, check_env, is_tracer  # noqa: F401  (re-exported)
from mjx_gait.model import load_model, robot_info
from mjx_gait.outcome import N_OUTPUT_STEPS, Outcome
from mjx_gait.params import FLOOR
from mjx_gait.rollout import make_rollout

_OWN_MAPS = ("values", "jacfwd", "jacfwd-split")  # maps the package builds (stored on disk)
CPU_CHUNK = 32  #: rollouts vmapped at once per CPU device (benchmarks/throughput.py --chunks)
#: at most this many rows per device in the ``jax.jacfwd`` programs (the joint-layout
#: program hung at 32 rows per device: docs/performance.md "Levers that worked")
JACOBIAN_CHUNK = 16


def default_chunk(devices) -> int | None:
    """``CPU_CHUNK`` on CPU devices; None (the whole shard at once) elsewhere."""
    return CPU_CHUNK if all(d.platform == "cpu" for d in devices) else None


def _chunked(fn, chunk: int | None):
    """vmap ``fn`` over a shard, ``chunk`` lanes at a time (``None``: all at once)."""
    vfn = jax.vmap(fn)
    if chunk is None:
        return vfn

    def run(d, e):
        if d.shape[0] <= chunk:
            return vfn(d, e)
        return jax.lax.map(lambda de: fn(*de), (d, e), batch_size=chunk)

    return run


def resolve_dtype(dtype) -> jnp.dtype:
    """float32 (default) or float64; float64 switches on ``jax_enable_x64`` (with a
    one-line warning that names the caller's line, not this package's)."""
    dt = jnp.dtype(dtype)
    if dt not in (jnp.dtype(jnp.float32), jnp.dtype(jnp.float64)):
        raise ValueError(f"dtype must be float32 or float64, got {dt}")
    if dt == jnp.float64 and not jax.config.jax_enable_x64:
        warnings.warn(
            "float64 requested: enabling jax_enable_x64 for this process",
            stacklevel=_outside_package_stacklevel(),
        )
        jax.config.update("jax_enable_x64", True)
    return dt


_PACKAGE_PREFIX = os.path.dirname(os.path.abspath(__file__)) + os.sep


def _outside_package_stacklevel() -> int:
    """``stacklevel`` for a ``warnings.warn`` in the caller of this function that points
    at the first frame outside this package (and outside ``runpy``, which runs
    ``python -m mjx_gait.x``); past the stack's end, Python names ``sys:1`` (one line)."""
    frame = sys._getframe(1)
    level = 1
    while frame is not None and (
        os.path.abspath(frame.f_code.co_filename).startswith(_PACKAGE_PREFIX)
        or frame.f_globals.get("__name__") == "runpy"
    ):
        frame = frame.f_back
        level += 1
    return level


class Evaluator(ParamsMixin):
    """Evaluate designs × floors in MJX.  Build with ``make_evaluator``.

    Attributes:
      model: the ``mujoco.MjModel`` (floor values are replaced per call).
      dtype: float32 or float64.
      rollout: the pure single-rollout function ``rollout(design, env) -> Outcome``
        (``design`` (4, 5) deg, ``env`` (n_params,)), for ``jax.vmap``/``jax.jacfwd``
        in your own studies.
      params: the uncertain parameters (``params.Parameter``) each env row holds.
      devices: the devices the batch is split over.

    ``Evaluator.from_rollout`` wraps any other rollout function the same way.
    It satisfies ``engine.Evaluator`` (engine "jax", with Jacobians).
    """

    engine = "jax"
    gives_jacobians = True

    def __init__(
        self, model: mujoco.MjModel, *, dtype, trajectory: bool, n_output_steps: int, devices,
        params, chunk: int | None | str, solver_tangents: str,
    ):  # fmt: skip
        """Every option as ``make_evaluator``'s (its defaults are the only ones)."""
        self.model = model
        self.info = robot_info(model)
        self.trajectory = trajectory
        self._setup(dtype, n_output_steps, devices, params, chunk)
        self.rollout = make_rollout(
            model,
            self.info,
            self.dtype,
            trajectory=trajectory,
            n_output_steps=self.n_output_steps,
            params=self.params,
            solver_tangents=solver_tangents,
        )
        self.solver_tangents = solver_tangents
        self._program_key = self._key_for_storing()
        self.map = self.batch_map(self.rollout, name="values")

    @classmethod
    def from_rollout(
        cls, rollout, *, params, n_output_steps: int = N_OUTPUT_STEPS, dtype=jnp.float32,
        devices=None, chunk: int | None | str = "auto",
    ) -> Evaluator:  # fmt: skip
        """An evaluator around any pure ``rollout(design (4, 5), env (n,)) -> Outcome``
        (e.g. an analytic stand-in, or your own MJX model): the same batching,
        sharding, FOSM and Monte Carlo machinery, without the bundled robot."""
        self = cls.__new__(cls)
        self.model, self.info, self.trajectory = None, None, False
        self.solver_tangents = None  # whatever ``rollout`` does
        self._program_key = None  # an arbitrary rollout: never stored on disk
        self._setup(dtype, n_output_steps, devices, params, chunk)
        self.rollout = rollout
        self.map = self.batch_map(rollout)
        return self

    def _setup(self, dtype, n_output_steps, devices, params, chunk):
        self.dtype = resolve_dtype(dtype)
        self.params = tuple(params)
        if not self.params:
            raise ValueError("params must name at least one uncertain parameter")
        self.n_output_steps = int(n_output_steps)
        if self.n_output_steps < 1:
            raise ValueError(f"n_output_steps must be >= 1, got {n_output_steps}")
        # jax.devices(): every device of every process (== local devices in one process)
        self.devices = list(devices) if devices is not None else jax.devices()
        self.mesh = Mesh(np.array(self.devices), ("batch",))
        if chunk == "auto":
            chunk = default_chunk(self.devices)
        elif chunk is not None and not (
            isinstance(chunk, (int, np.integer)) and not isinstance(chunk, bool) and chunk >= 1
        ):
            raise ValueError(f"chunk must be a whole number >= 1, None or 'auto', got {chunk!r}")
        self.chunk = None if chunk is None else int(chunk)
        self._maps = {}  # further batch maps (e.g. values + Jacobians), built on first use

    def cached_map(self, name: str, fn, *, chunk: int | None | str = "same"):
        """``batch_map(fn, chunk=chunk)`` built once per evaluator under ``name`` (one
        compile per shape).

        ``name`` must identify ``fn`` (and ``chunk``) for this evaluator: the package's
        own maps ("values", "jacfwd", "jacfwd-split") are stored on disk under it
        (``mjx_gait.programs``)."""
        if name not in self._maps:
            own = name if name in _OWN_MAPS else None
            self._maps[name] = self.batch_map(fn, name=own, chunk=chunk)
        return self._maps[name]

    @property
    def jacobian_chunk(self) -> int | None:
        """Rows per device at once in the ``jax.jacfwd`` programs: ``chunk``, at most
        ``JACOBIAN_CHUNK`` (None when ``chunk`` is None)."""
        return None if self.chunk is None else min(self.chunk, JACOBIAN_CHUNK)

    def _key_for_storing(self) -> str | None:
        """What, besides the arguments, decides this evaluator's programs; None if
        something the key cannot see might (``mjx_gait.programs``)."""
        if self.multi_process or not all(params_lib.is_own(p) for p in self.params):
            return None
        devices = tuple((d.platform, d.device_kind, d.id) for d in self.devices)
        return repr(
            (
                programs.model_fingerprint(self.model),
                str(self.dtype),
                self.n_output_steps,
                self.trajectory,
                self.chunk,
                self.solver_tangents,
                tuple((p.name, p.unit) for p in self.params),
                devices,
            )
        )

    @property
    def n_devices(self) -> int:
        return len(self.devices)

    def batch_map(self, fn, *, name: str | None = None, chunk: int | None | str = "same"):
        """Jit, vmap and shard any per-rollout ``fn(design, env) -> pytree`` over
        a flat batch whose size is a multiple of ``n_devices`` (``run_flat`` pads);
        each device runs its shard ``chunk`` rollouts at a time (``"same"``:
        ``self.chunk``).

        Returns a ``programs.StoredProgram`` (called like the jitted function).
        ``name`` is for the package's own maps, which are kept traced on disk."""
        spec = PartitionSpec("batch")
        chunk = self.chunk if isinstance(chunk, str) and chunk == "same" else chunk
        sharded = jax.shard_map(
            _chunked(fn, chunk),
            mesh=self.mesh,
            in_specs=(spec, spec),
            out_specs=spec,
            check_vma=False,
        )
        key = None if name is None or self._program_key is None else f"{self._program_key}/{name}"
        return programs.StoredProgram(jax.jit(sharded), key, NamedSharding(self.mesh, spec))

    def padded_size(self, n: int) -> int:
        return int(math.ceil(n / self.n_devices) * self.n_devices)

    def flatten(self, designs, env):
        """Validated (N, 4, 5) designs and (N, 2) floors for the flat batch, plus the
        output shape (B,) or (B, P)."""
        if is_tracer(designs) or is_tracer(env):
            d, e = jnp.asarray(designs), jnp.asarray(env)
        else:
            d = check_designs(designs, fixed_zero=self.model is not None)
            e = check_env(env, d.shape[0], self.params)
        b, n = d.shape[0], self.n_params
        if e.ndim == 1:
            e = jnp.broadcast_to(e, (b, n))
        if e.ndim == 2:
            return jnp.asarray(d, self.dtype), jnp.asarray(e, self.dtype), (b,)
        p = e.shape[1]
        dd = jnp.repeat(jnp.asarray(d, self.dtype), p, axis=0)
        ee = jnp.broadcast_to(jnp.asarray(e, self.dtype), (b, p, n)).reshape(b * p, n)
        return dd, ee, (b, p)

    def run_flat(self, fn_map, *args):
        """Pad the flat batch to the device count, run ``fn_map``, trim."""
        n = args[0].shape[0]
        n_pad = self.padded_size(n)
        if n_pad != n:
            args = tuple(jnp.concatenate([a, jnp.repeat(a[:1], n_pad - n, 0)]) for a in args)
        sharding = NamedSharding(self.mesh, PartitionSpec("batch"))
        if self.multi_process:
            return self._run_multi_process(fn_map, sharding, n, args)
        args = tuple(jax.device_put(a, sharding) for a in args)
        out = fn_map(*args)
        return jax.tree_util.tree_map(lambda x: x[:n], out)

    @property
    def multi_process(self) -> bool:
        """True when the devices span several processes (``jax.distributed``)."""
        return len({d.process_index for d in self.devices}) > 1

    def _run_multi_process(self, fn_map, sharding, n, args):
        # Every process passes the same whole batch (as in one process); each puts
        # only the rows of its own devices, and every process gets the whole result.
        from jax.experimental import multihost_utils

        if any(is_tracer(a) for a in args):
            raise ValueError("a multi-process evaluator takes concrete arrays, not tracers")
        host = [np.asarray(a) for a in args]
        args = tuple(
            jax.make_array_from_callback(h.shape, sharding, lambda idx, h=h: h[idx]) for h in host
        )
        out = multihost_utils.process_allgather(fn_map(*args), tiled=True)
        return jax.tree_util.tree_map(lambda x: jnp.asarray(x[:n]), out)

    def __call__(self, designs, env) -> Outcome:
        """Outcome of every (design, floor) pair; see the module docstring for shapes."""
        d, e, shape = self.flatten(designs, env)
        out = self.run_flat(self.map, d, e)
        return jax.tree_util.tree_map(lambda x: x.reshape(shape + x.shape[1:]), out)


def make_evaluator(
    model: mujoco.MjModel | None = None,
    *,
    xml_path: str | None = None,
    dtype=None,
    trajectory: bool = False,
    n_output_steps: int = N_OUTPUT_STEPS,
    devices=None,
    params=FLOOR,
    chunk: int | None | str = "auto",
    solver_tangents: str = "implicit",
    engine: str = "jax",
    nthread: int | None = None,
    early_stop: bool = False,
) -> engine_lib.Evaluator:
    """Build the batched evaluator for the bundled robot (or ``model``/``xml_path``).

    Both engines satisfy the protocol ``engine.Evaluator`` (docs/api.md): the default
    returns the MJX ``Evaluator``; ``engine="c"`` an ``engine_c.CEvaluator``: the same call
    and ``Outcome`` computed in C MuJoCo (``mujoco.rollout``, float64, values only; see
    ``mjx_gait.engine_c``).

    Args:
      model: a ``mujoco.MjModel`` from ``load_model``; default: the bundled robot.
      xml_path: load this MJCF instead (same joints, actuators and floor).
      dtype: ``jnp.float32`` (default of engine "jax", optimization) or ``jnp.float64``
        (derivative checks; switches on ``jax_enable_x64``); engine "c" is float64 only.
      trajectory: also return the centre-of-mass trajectory ``com`` (B[, P], 240, 3) mm.
      n_output_steps: 0.02 s steps per rollout (240 = the paper's 4.8 s).
      devices: devices to shard over (default: ``jax.devices()``, every device of
        every process).
      params: the uncertain parameters each ``env`` row holds (default
        ``FLOOR`` = (friction, restitution)); see ``params.Parameter``.
      chunk: rollouts vmapped at once on each device; ``"auto"`` (default):
        ``CPU_CHUNK`` on CPU, the whole shard on GPU; ``None``: never chunk.
        The ``jax.jacfwd`` programs (FOSM) use at most ``JACOBIAN_CHUNK`` of it.
        Results do not depend on it beyond float rounding.
      solver_tangents: ``"implicit"`` (default) or ``"unrolled"``: how ``jax.jacfwd``
        passes MJX's constraint solver (``rollout.make_rollout``); values do not
        depend on it.
      engine: ``"jax"`` (default): MJX, batched and differentiable; ``"c"``: C MuJoCo,
        values only (``devices``, ``chunk``, ``solver_tangents`` are JAX's).
      nthread: engine "c" only: threads of ``mujoco.rollout`` (default one per core).
      early_stop: engine "c" only: stop each rollout once it has fallen (faster for
        searches that propose many fallers; values equal to solver tolerance, not
        bit for bit; ``engine_c.CEvaluator``).
    """
    if engine not in engine_lib.ENGINES:
        raise ValueError(f"engine must be 'jax' or 'c', got {engine!r}")
    if engine == "c" and dtype is not None and jnp.dtype(dtype) != jnp.float64:
        raise ValueError(f"engine='c' runs in float64 only, got dtype {jnp.dtype(dtype)}")
    other = "jax" if engine == "c" else "c"
    given_options_of = {  # the options of the other engine, and whether each was given
        "jax": {
            "devices": devices is not None,
            "chunk": not (chunk is None or (isinstance(chunk, str) and chunk == "auto")),
            "solver_tangents": solver_tangents != "implicit",
        },
        "c": {"nthread": nthread is not None, "early_stop": bool(early_stop)},
    }
    for name, given in given_options_of[other].items():
        if given:
            raise ValueError(f"{name}= is an option of engine='{other}', not of engine='{engine}'")
    if model is None:
        model = load_model(xml_path=xml_path)
    if engine == "c":
        from mjx_gait import engine_c  # lazily: it is not needed by the MJX evaluator

        return engine_c.CEvaluator(
            model, trajectory=trajectory, n_output_steps=n_output_steps, params=params,
            nthread=nthread, early_stop=early_stop,
        )  # fmt: skip
    return Evaluator(
        model, dtype=jnp.float32 if dtype is None else dtype, trajectory=trajectory,
        n_output_steps=n_output_steps, devices=devices, params=params, chunk=chunk,
        solver_tangents=solver_tangents,
    )  # fmt: skip
