"""mjx_gait: robust open-loop gaits for sensorless servo bipeds in batched, differentiable MJX.

Public API (see README.md)::

    import mjx_gait as mg
    evaluate = mg.make_evaluator()                 # bundled robot, 4.8 s, 240 steps
    out = evaluate(mg.PRESETS["mjx-ro0"][None], [0.1, 0.1])
    ref = mg.simulate_reference(mg.PRESETS["mjx-ro0"], friction=0.1, restitution=0.1)
    spread = mg.fosm(mg.PRESETS["mjx-ro0"][None], mean=(0.1, 0.1), sigma=(0.01, 0.01))

The face is lazy (PEP 562): ``import mjx_gait`` imports neither JAX nor MuJoCo;
each name is imported from its module when first used.  Importing sets no JAX
flags and starts no JAX backend; entry points call
``mjx_gait.runtime.configure()`` for host devices and the compilation cache.
Every module that imports MuJoCo first imports ``mjx_gait._gl``, which on
Linux defaults ``MUJOCO_GL`` to ``egl`` when unset, for ``mjx_gait.video``.

Modules: ``search`` (annealing host loop), ``anneal`` (kernels), ``objective``,
``robust`` (the pipeline), ``uncertainty`` (FOSM, FD, Monte Carlo), ``plots``,
``video``, ``export`` (servo key frames), ``study``; commands in ``mjx_gait.cli``.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

#: public name -> module that defines it
_LAZY = {
    "Evaluator": "evaluator",
    "make_evaluator": "evaluator",
    "FREE": "gait",
    "LOWER": "gait",
    "PRESETS": "gait",
    "SERVOS": "gait",
    "UPPER": "gait",
    "gait_function": "gait",
    "joint_targets": "gait",
    "key_poses": "gait",
    "load_model": "model",
    "simulate_reference": "reference",
    "FLOOR": "params",
    "Outcome": "outcome",
    "Parameter": "params",
    "finite_difference": "uncertainty",
    "fosm": "uncertainty",
    "monte_carlo": "uncertainty",
}
__all__ = sorted(_LAZY)


def __getattr__(name: str):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'mjx_gait' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"mjx_gait.{module}"), name)
    globals()[name] = value  # later lookups skip __getattr__
    return value


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
