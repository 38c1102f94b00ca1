"""mjx_gait: robust open-loop gaits for sensorless servo bipeds in batched, differentiable MJX.

Public API (see README.md)::

    import mjx_gait as mg
    evaluate = mg.make_evaluator()                 # bundled robot, 4.8 s, 240 steps
    out = evaluate(mg.PRESETS["paper-sa483"][None], [[0.1, 0.1]])
    ref = mg.simulate_reference(mg.PRESETS["paper-sa483"], friction=0.1, restitution=0.1)
    spread = mg.fosm(mg.PRESETS["mjx-sa0"][None], mean=(0.1, 0.1), sigma=(0.01, 0.01))

Importing the package sets no JAX flags and does not start a JAX backend; entry
points call ``mjx_gait.runtime.configure()`` for host devices and the
compilation cache.  On Linux it defaults ``MUJOCO_GL`` to ``egl`` when unset
(MuJoCo picks its GL backend when first imported; see ``mjx_gait._gl``), for
``mjx_gait.video``.  Figures: ``mjx_gait.plots``; videos: ``mjx_gait.video``.
"""

from mjx_gait import _gl  # noqa: F401  (first: before anything imports mujoco)
from mjx_gait.evaluator import Evaluator, make_evaluator
from mjx_gait.gait import (
    FREE,
    LOWER,
    PRESETS,
    SERVOS,
    UPPER,
    gait_function,
    joint_targets,
    key_poses,
)
from mjx_gait.model import load_model
from mjx_gait.reference import simulate_reference
from mjx_gait.rollout import FLOOR, Outcome, Parameter
from mjx_gait.uncertainty import finite_difference, fosm, monte_carlo

__version__ = "0.1.0"

__all__ = [
    "Evaluator",
    "FLOOR",
    "FREE",
    "LOWER",
    "Outcome",
    "PRESETS",
    "Parameter",
    "SERVOS",
    "UPPER",
    "gait_function",
    "joint_targets",
    "key_poses",
    "load_model",
    "make_evaluator",
    "finite_difference",
    "fosm",
    "monte_carlo",
    "simulate_reference",
]
