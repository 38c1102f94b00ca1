"""Traced programs kept on disk (mjx_gait.programs): loaded instead of traced,
the same numbers, torn files survived, and nothing stored that the key cannot see."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import STAND_SWAY, WALKER

import mjx_gait as mg
from mjx_gait import programs
from mjx_gait.rollout import FLOOR, Parameter


@pytest.fixture
def store(tmp_path, monkeypatch):
    monkeypatch.setattr(programs, "store_dir", lambda: tmp_path)
    return tmp_path


def test_a_second_evaluator_loads_the_stored_program_and_gives_the_same_numbers(store):
    """The default evaluator at B = 2: the program a deterministic search compiles, so the
    compile is found in the session's compilation cache (the store under test is this
    test's own folder: tracing, storing and loading are all done here)."""
    designs, env = np.stack([STAND_SWAY, WALKER]), [0.1, 0.1]
    ev1 = mg.make_evaluator()
    out1 = ev1(designs, env)
    assert ev1.map.traced == 1
    (stored,) = store.glob("*.jaxexport")

    ev2 = mg.make_evaluator()  # as in a new process
    out2 = ev2(designs, env)
    assert ev2.map.traced == 0  # loaded, not traced
    for k in ("y_d", "x_d", "r_d", "z_h", "n_s"):
        np.testing.assert_array_equal(np.asarray(getattr(out2, k)), np.asarray(getattr(out1, k)))

    stored.write_bytes(stored.read_bytes()[:100])  # torn (a crash while writing elsewhere)
    ev3 = mg.make_evaluator()
    out3 = ev3(designs, env)
    assert ev3.map.traced == 1  # traced again ...
    np.testing.assert_array_equal(np.asarray(out3.y_d), np.asarray(out1.y_d))
    assert [p.name for p in store.glob("*.jaxexport")] == [stored.name]
    assert len(stored.read_bytes()) > 100  # ... and rewritten whole
    assert not list(store.glob(".tmp-*"))

    # a call from inside the user's own jit is traced with it, never stored (traced only:
    # its numbers inside a jit are test_evaluator's test_evaluator_composes_under_jit)
    d, e, _ = ev1.flatten(designs, env)
    lowered = jax.jit(lambda d, e: ev1.map(d, e).y_d).lower(d, e)
    assert lowered.out_info.shape == np.shape(out1.y_d)
    assert ev1.map.traced == 1 and len(list(store.glob("*.jaxexport"))) == 1


@pytest.mark.x64
def test_the_key_sees_every_setting_and_unknown_code_is_never_stored(store):
    base = mg.make_evaluator(n_output_steps=3)
    keys = {base._program_key}
    for kw in (
        dict(n_output_steps=4),
        dict(dtype=jnp.float64),
        dict(trajectory=True),
        dict(chunk=None),
        dict(solver_tangents="unrolled"),
        dict(devices=jax.devices()[:1]),
    ):
        keys.add(mg.make_evaluator(**{"n_output_steps": 3, **kw})._program_key)
    assert None not in keys and len(keys) == 7
    m = mg.load_model()
    m.geom_size[m.geom("torso").id, 0] *= 1.1  # another model, the same settings
    assert mg.make_evaluator(m, n_output_steps=3)._program_key not in keys

    mine = Parameter("mine", "1", 1.0, lambda mx, info, v: mx)
    assert mg.make_evaluator(n_output_steps=3, params=FLOOR + (mine,))._program_key is None
    toy = mg.Evaluator.from_rollout(lambda d, u: mg.Outcome(*([u[0]] * 4), 240), params=FLOOR)
    assert toy.map.key is None
    assert base.cached_map("someone-elses", lambda d, u: u).key is None
    assert not list(store.iterdir())  # nothing was called, nothing written
