"""The command settings of the annealing commands (``python -m mjx_gait.sa`` and
``.robust``): what is evaluated, on which floor, from where — apart from the search
algorithm's settings (``search.ALGORITHM_DEFAULTS``)."""

from __future__ import annotations

RUN_DEFAULTS = {
    "start": "paper-initial",  # start design: a preset or a design / results file
    "friction": 0.1,  # nominal floor friction mu_1
    "restitution": 0.1,  # nominal floor restitution mu_2
    "gamma": 1.0,  # penalty coefficient γ of Eq. 16 (the objective's, not the search's)
    "xml": None,  # robot MJCF (None: the bundled one)
    "engine": "jax",  # the evaluator: "jax" (MJX) or "c" (C MuJoCo, values only)
}
