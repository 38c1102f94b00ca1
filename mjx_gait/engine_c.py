"""The evaluator's call on C MuJoCo: ``make_evaluator(engine="c")``, values only.

``CEvaluator`` takes the same call as the MJX ``Evaluator`` — designs (B, 4, 5)
[deg], floors ``env`` shaped (n,), (B, n), (B, P, n) or (1, P, n) — validates it
with the same functions (``inputs.check_designs``, ``inputs.check_env``, so
bad input gets the same one-line messages) and returns an ``Outcome`` with the
same fields, units and fall rules as ``reference.simulate_reference``, computed
in float64 by ``mujoco.rollout``: one thread per core, one ``MjModel`` copy per
distinct env row in the batch (``model_for``: each parameter's ``Parameter.set_model``,
the C side of the same definition whose ``apply`` the MJX rollout runs), the
targets of ``gait.joint_targets`` at every physics step.  A parameter without a C
setter is refused in one line.  The fall rules and the heading are ``mjx_gait.outcome``'s,
with libm's ``atan2`` as in the reference.  JAX-free: importing it imports no JAX.

How the outputs come out of the recorded states: ``mujoco.rollout`` records
the full physics state after every physics step; the fall rules are applied
to the states at the end of each 0.02 s output step, as the reference does,
and N_s is the number of output steps completed before the first failure;
Y_d, X_d, Z_h, R_d are those of the last good step (R_d sums the wrapped
heading changes of the good steps in order, as the reference does).

A MuJoCo warning (bad qacc, as the reference checks; also bad qpos or qvel,
or a full constraint arena, which do not occur on this model) stops
``mujoco.rollout``'s trajectory, which then repeats its last state: the engine
finds the warning's physics step from the recorded simulation time (it stops
advancing, or restarts at one step after MuJoCo's automatic reset) and counts
the output step that holds it as failed.  One extra physics step is simulated
past the end so that a warning in the very last step is seen too.

Values only: the C engine has no ``jax.jacfwd``, ``jax.jit`` or ``jax.vmap``;
asking it for Jacobians (``uncertainty.fosm``, ``values_and_jacobians``),
batch maps or traced inputs raises a one-line ``ValueError`` that names
``engine="jax"``.  Finite differences and Monte Carlo are values-only and work.
"""

from __future__ import annotations

import copy
import math
import os
import threading

from mjx_gait import _gl  # noqa: F401  (before mujoco: it picks the GL backend)

# isort: split
import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from mjx_gait import outcome  # the fall rules and heading of every engine
from mjx_gait.engine import ParamsMixin
from mjx_gait.gait import joint_targets
from mjx_gait.inputs import check_designs, check_env, is_tracer
from mjx_gait.model import robot_info
from mjx_gait.outcome import N_OUTPUT_STEPS, OUTPUT_DT_S, Outcome
from mjx_gait.params import FLOOR, controls_of, has_controls

ENGINE = "c"
#: rollouts per ``mujoco.rollout`` call (at least 8 per thread): bounds the recorded
#: states to about 1.4 MB per rollout of 4.8 s, ~180 MB per call, freed after the call
ROLLOUTS_PER_CALL = 128
#: ``early_stop``: output steps (0.02 s each) every rollout runs before survivors rerun
EARLY_STOP_PROBE = 30
_STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS.value
_CTRL = mujoco.mjtState.mjSTATE_CTRL.value


def values_only_error(what: str) -> ValueError:
    """The one-line error for anything the C engine cannot give (derivatives, traces)."""
    return ValueError(
        f"{what} needs JAX; the C engine (engine='c') gives values only: "
        'use make_evaluator(engine="jax")'
    )


def default_nthread() -> int:
    """One thread per core this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def _check_settable(params) -> None:
    """A one-line error for a parameter without a C setter (``Parameter.set_model``)."""
    for p in params:
        if p.set_model is None:
            raise ValueError(
                f"parameter {p.name!r} has no C setter (Parameter.set_model), so engine='c' "
                'cannot set it; write one or use make_evaluator(engine="jax")'
            )


_atan2 = np.frompyfunc(math.atan2, 2, 1)  # libm's, as the reference (numpy's differs in ulps)


def _libm_atan2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``math.atan2`` element by element, float64."""
    return _atan2(a, b).astype(np.float64)


class CEvaluator(ParamsMixin):
    """Evaluate designs × floors in C MuJoCo (``mujoco.rollout``), float64, values only.

    Build with ``make_evaluator(engine="c")``; call like ``Evaluator``:
    ``ev(designs (B, 4, 5) deg, env) -> Outcome`` of numpy arrays (B,) or (B, P)
    (Y_d, X_d, Z_h in mm, R_d in deg, N_s int32; ``com`` (..., n_output_steps, 3) mm
    with ``trajectory=True``).

    Attributes:
      engine: ``"c"``.
      model: the ``mujoco.MjModel`` (never changed: each floor runs on a copy).
      info: ``robot_info(model)``.
      dtype: float64 (C MuJoCo's ``mjtNum``).
      trajectory, n_output_steps, params: as for ``Evaluator``.
      nthread: threads of ``mujoco.rollout`` (default one per core).
      n_devices: 1 — the C engine does not shard over JAX devices; its
        parallelism is ``nthread`` threads in this process.
      chunk: None (no vmapped lanes).
      rollouts_per_call: rollouts per ``mujoco.rollout`` call (memory bound).
      early_stop: run every rollout for ``EARLY_STOP_PROBE`` output steps (0.6 s)
        first and stop those that have fallen by then; the others run again from
        the start.  The values are those of the default run, bit for bit (a fallen
        rollout's outputs are those of its last good state); a search that
        proposes many early fallers simulates far fewer steps, a batch of walkers
        12.5 % more (the probe).
    """

    engine = ENGINE
    gives_jacobians = False
    n_devices = 1
    chunk = None
    solver_tangents = None

    def __init__(
        self,
        model: mujoco.MjModel,
        *,
        trajectory: bool = False,
        n_output_steps: int = N_OUTPUT_STEPS,
        params=FLOOR,
        nthread: int | None = None,
        rollouts_per_call: int = ROLLOUTS_PER_CALL,
        early_stop: bool = False,
    ):
        self.model = model
        self.info = robot_info(model)
        self.dtype = np.dtype(np.float64)
        self.trajectory = bool(trajectory)
        self.params = tuple(params)
        if not self.params:
            raise ValueError("params must name at least one uncertain parameter")
        _check_settable(self.params)
        self._has_controls = has_controls(self.params)
        self.n_output_steps = int(n_output_steps)
        if self.n_output_steps < 1:
            raise ValueError(f"n_output_steps must be >= 1, got {n_output_steps}")
        if nthread is None:
            nthread = default_nthread()
        if isinstance(nthread, bool) or not isinstance(nthread, (int, np.integer)) or nthread < 1:
            raise ValueError(f"nthread must be a whole number >= 1, got {nthread!r}")
        self.nthread = int(nthread)
        r = rollouts_per_call
        if isinstance(r, bool) or not isinstance(r, (int, np.integer)) or r < 1:
            raise ValueError(f"rollouts_per_call must be a whole number >= 1, got {r!r}")
        self.rollouts_per_call = max(int(r), 8 * self.nthread)
        self.early_stop = bool(early_stop)
        self._n_sub = self.info.n_substeps
        self._n_phys = self.n_output_steps * self._n_sub
        if abs(self._n_sub * model.opt.timestep - OUTPUT_DT_S) > 1e-9:
            raise ValueError(f"timestep {model.opt.timestep} s must divide {OUTPUT_DT_S} s")
        d0 = mujoco.MjData(model)
        self._state0 = np.empty(mujoco.mj_stateSize(model, _STATE))
        mujoco.mj_getState(model, d0, self._state0, _STATE)
        self._qpos_at = mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_TIME.value)
        self._qvel_at = self._qpos_at + model.nq
        self._datas = [mujoco.MjData(model) for _ in range(self.nthread)]
        self._kin = mujoco.MjData(model)  # for the centre-of-mass trajectory
        self._pool = mj_rollout.Rollout(nthread=self.nthread)
        self._lock = threading.Lock()  # one call at a time: the MjData are shared

    # -- the Evaluator interface -------------------------------------------------

    def flatten(self, designs, env):
        """Validated (N, 4, 5) designs and (N, n) floors of the flat batch, plus the
        output shape (B,) or (B, P); numpy float64.  The same checks and messages
        as ``Evaluator.flatten``."""
        d, e, rows, shape = self._flat(designs, env)
        return d[rows], e, shape

    def _flat(self, designs, env):
        if is_tracer(designs) or is_tracer(env):
            raise values_only_error("a traced call (jax.jit, jax.vmap, jax.jacfwd)")
        d = check_designs(designs, fixed_zero=True)
        e = check_env(env, d.shape[0], self.params)
        b, n = d.shape[0], self.n_params
        if e.ndim == 1:
            return d, np.broadcast_to(e, (b, n)), np.arange(b), (b,)
        if e.ndim == 2:
            return d, e, np.arange(b), (b,)
        p = e.shape[1]
        ee = np.broadcast_to(e, (b, p, n)).reshape(b * p, n)
        return d, ee, np.repeat(np.arange(b), p), (b, p)

    def __call__(self, designs, env) -> Outcome:
        """Outcome of every (design, floor) pair; shapes as for ``Evaluator``."""
        d, e, rows, shape = self._flat(designs, env)
        with self._lock:
            out = self._simulate(d, rows, e)
        return Outcome(*(None if x is None else x.reshape(shape + x.shape[1:]) for x in out))

    def rollout(self, design, env) -> Outcome:
        """One design (4, 5) [deg] on one floor (n,): an ``Outcome`` of numpy scalars."""
        if is_tracer(design) or is_tracer(env):
            raise values_only_error("a traced rollout (jax.jit, jax.vmap, jax.jacfwd)")
        out = self(np.asarray(design, dtype=float)[None], np.asarray(env, dtype=float)[None])
        return Outcome(*(None if x is None else x[0] for x in out))

    def batch_map(self, fn, *, name=None, chunk="same"):
        raise values_only_error("batch_map (a jitted, sharded map)")

    def cached_map(self, name, fn, *, chunk="same"):
        raise values_only_error(f"cached_map {name!r} (a jitted, sharded map)")

    def run_flat(self, fn_map, *args):
        raise values_only_error("run_flat (a jitted, sharded map)")

    def close(self) -> None:
        """Stop the thread pool (also done when the evaluator is garbage-collected)."""
        if self._pool is not None:
            self._pool.close()
            self._pool = None

    # -- the simulation ----------------------------------------------------------

    def model_for(self, values) -> mujoco.MjModel:
        """A copy of ``model`` with one env row ``values`` (n_params,) set by each
        parameter's ``set_model``: the ``MjModel`` that row's rollouts run on."""
        m = copy.copy(self.model)
        for p, v in zip(self.params, values, strict=True):
            p.set_model(m, float(v))
        return m

    def _simulate(self, designs, rows, envs):
        """Flat outputs (N,) for rows ``rows`` (design index of each) on floors ``envs``."""
        if self._pool is None:
            raise RuntimeError("this C evaluator was closed")
        n = len(rows)
        floors, floor_of = np.unique(envs, axis=0, return_inverse=True)
        floor_of = floor_of.reshape(-1)
        models = [self.model_for(f) for f in floors]
        per = min(self.rollouts_per_call, n)
        nstep = self._n_phys + 1  # one step past the end: a warning in the last step shows
        nstate = self._state0.size
        state = np.empty((per, nstep, nstate))
        state0 = np.ascontiguousarray(np.broadcast_to(self._state0, (per, nstate)))
        ctrl = np.empty((per, nstep, self.model.nu))  # targets [rad] at every physics step
        parts = []
        for lo in range(0, n, per):
            hi = min(lo + per, n)
            k = hi - lo
            self._controls(designs, rows[lo:hi], envs[lo:hi], ctrl[:k])
            ms = [models[i] for i in floor_of[lo:hi]]
            if self.early_stop:
                self._probed(ms, state0[:k], ctrl[:k], state[:k])
            else:
                self._pool.rollout(
                    ms, self._datas, state0[:k], ctrl[:k], control_spec=_CTRL,
                    skip_checks=True, nstep=nstep, state=state[:k], chunk_size=1,
                )  # fmt: skip
            parts.append(self._outputs(state[:k]))
        return tuple(None if p[0] is None else np.concatenate(p) for p in zip(*parts, strict=True))

    def _probed(self, models, state0, ctrl, state) -> None:
        """``early_stop``: fill ``state`` (k, nstep, nstate).  Every rollout first runs
        ``EARLY_STOP_PROBE`` output steps; one that has fallen by then keeps its
        last state from there on (time frozen, which ``_outputs`` reads as a stop
        after the fall); the others run again from the start over the whole horizon,
        so their states are those of the default run, bit for bit."""
        k, nstep = state.shape[:2]
        probe = min(EARLY_STOP_PROBE * self._n_sub, nstep)
        head = np.empty((k, probe, state.shape[2]))  # contiguous: rollout writes it raw
        self._pool.rollout(
            models, self._datas, state0, np.ascontiguousarray(ctrl[:, :probe]),
            control_spec=_CTRL, skip_checks=True, nstep=probe, state=head, chunk_size=1,
        )  # fmt: skip
        state[:, :probe] = head
        if probe == nstep:
            return
        ok = self._step_ok(head, probe // self._n_sub)[0]
        fell = ~ok.all(axis=1)
        state[fell, probe:] = state[fell, probe - 1 : probe]
        go = np.flatnonzero(~fell)
        if go.size:
            full = np.empty((go.size, nstep, state.shape[2]))
            self._pool.rollout(
                [models[i] for i in go], self._datas, state0[go],
                np.ascontiguousarray(ctrl[go]), control_spec=_CTRL, skip_checks=True,
                nstep=nstep, state=full, chunk_size=1,
            )  # fmt: skip
            state[go] = full

    def _controls(self, designs, rows, envs, out) -> None:
        """``gait.joint_targets`` [rad] of design ``rows[j]`` into ``out[j]`` (nstep, nu),
        with the control-side parameters of env row ``envs[j]`` (``params.controls_of``:
        latency, offsets) as the MJX rollout applies them.

        One design at a time into the reused buffer (a design on several floors, in
        consecutive rows, once): ~5x faster than one batched call, whose large
        temporaries are fresh pages on every call.  The same numbers, bit for bit."""
        dt, nstep = self.info.timestep_s, out.shape[1]
        last = None
        for j, b in enumerate(rows):
            c = controls_of(self.params, envs[j], self.model.nu) if self._has_controls else None
            delay = None if c is None else float(c.delay_s)
            if (b, delay) != last:  # (nstep, nu), float64
                u, last = joint_targets(designs[b], dt, nstep * dt, delay), (b, delay)
            if c is None:
                out[j] = u
            else:
                np.add(u, c.offset_rad, out=out[j])

    def _step_ok(self, s: np.ndarray, n_out: int):
        """``(ok, q)``: whether each of the first ``n_out`` output steps of the states
        ``s`` (k, >= n_out * n_sub, nstate) passes the fall rules and shows no MuJoCo
        warning, (k, n_out) bool; and the positions at each step's end (k, n_out, nq)."""
        k, n_sub = s.shape[0], self._n_sub
        nq, nv = self.model.nq, self.model.nv
        ends = np.arange(1, n_out + 1) * n_sub - 1
        q = s[:, ends, self._qpos_at : self._qpos_at + nq]  # (k, J, nq) at each step's end
        v = s[:, ends, self._qvel_at : self._qvel_at + nv]
        # warnings: time stops (frozen trajectory) or restarts (MuJoCo's reset)
        t = s[:, :, 0]
        prev = np.concatenate([np.full((k, 1), self._state0[0]), t[:, :-1]], axis=1)
        back = t <= prev
        f = back.argmax(axis=1)
        rk = np.arange(k)
        warn_step = np.where(t[rk, f] < prev[rk, f], f, f - 1)  # physics step of the warning
        warn_out = np.where(back.any(axis=1), warn_step // n_sub, n_out)
        with np.errstate(invalid="ignore", over="ignore"):
            ok = outcome.standing(q, v) & (np.arange(n_out)[None, :] < warn_out[:, None])
        return ok, q

    def _outputs(self, s: np.ndarray):
        """Outcome fields (k,) from recorded states ``s`` (k, nstep + 1, nstate)."""
        k, n_out, nq = s.shape[0], self.n_output_steps, self.model.nq
        ok, q = self._step_ok(s, n_out)
        rk = np.arange(k)
        n_s = np.where(ok.all(axis=1), n_out, ok.argmin(axis=1)).astype(np.int32)
        with np.errstate(invalid="ignore", over="ignore"):
            q0 = self._state0[self._qpos_at : self._qpos_at + nq]
            qq = np.concatenate([np.broadcast_to(q0, (k, 1, nq)), q], axis=1)  # (k, J + 1, nq)
            yaw = outcome.heading(qq[..., 3:7], atan2=_libm_atan2)
            dyaw = outcome.heading_increment(yaw[:, 1:], yaw[:, :-1])
            acc = np.concatenate([np.zeros((k, 1)), np.cumsum(dyaw, axis=1)], axis=1)
        end = qq[rk, n_s]  # the last good state (the initial one if n_s = 0)
        com = self._com(qq, n_s) if self.trajectory else None
        return (
            (end[:, 1] - q0[1]) * 1000.0,
            (end[:, 0] - q0[0]) * 1000.0,
            np.rad2deg(acc[rk, n_s]),
            end[:, 2] * 1000.0,
            n_s,
            com,
        )

    def _com(self, qq: np.ndarray, n_s: np.ndarray) -> np.ndarray:
        """Pelvis-subtree centre of mass [mm] (k, J, 3) at each output step, frozen at
        the last good state after a fall (as ``simulate_reference``)."""
        k, n_out = len(n_s), self.n_output_steps
        m, d, body = self.model, self._kin, self.info.pelvis_body
        com = np.empty((k, n_out, 3))

        def at(qpos):
            d.qpos[:] = qpos
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            return d.subtree_com[body] * 1000.0

        for r in range(k):
            ns = int(n_s[r])
            for j in range(ns):
                com[r, j] = at(qq[r, j + 1])
            if ns < n_out:  # fallen at step ns: the last good state from there on
                com[r, ns:] = at(qq[r, ns])
        return com
