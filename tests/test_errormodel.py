"""Error models as data (mjx_gait.errormodel): presets, moments, reproducibility, scaling,
the Mahalanobis order, and one-line errors for bad files.  No JAX, no MJX."""

import json

import numpy as np
import pytest

from mjx_gait import errormodel as em
from mjx_gait.gait import SERVOS


def test_presets_load_with_the_issue_numbers():
    assert set(em.PRESETS) >= {"paper", "hobby"}
    paper = em.load("paper")
    assert paper.columns == ("friction", "restitution") and paper.D == 2
    np.testing.assert_array_equal(paper.mean, [0.1, 0.1])
    np.testing.assert_array_equal(paper.std, [0.01, 0.01])
    hobby = em.load("hobby")
    assert hobby.D == 2 + 3 * 10 + 1 + 1
    assert hobby.factor_names == ("friction", "restitution", "offset", "stiffness", "torque",
                                  "torso_mass", "latency")  # fmt: skip
    sl = hobby.slices()
    assert hobby.columns[sl["offset"]] == tuple(f"offset[{s}]" for s in SERVOS)
    assert set(hobby.groups[sl["stiffness"]]) == {"stiffness"}
    np.testing.assert_array_equal(hobby.std[sl["offset"]], 0.5)
    np.testing.assert_array_equal(hobby.std[sl["stiffness"]], 0.1)
    np.testing.assert_array_equal(hobby.std[sl["torque"]], 0.1)
    np.testing.assert_array_equal(hobby.std[sl["torso_mass"]], 0.05)
    np.testing.assert_allclose(hobby.std[sl["latency"]], 10 / np.sqrt(12))
    nominal = hobby.split(hobby.nominal[None])
    assert nominal["friction"][0] == 0.1 and nominal["latency"][0] == 0.0
    np.testing.assert_array_equal(nominal["offset"], np.zeros((1, 10)))
    np.testing.assert_array_equal(nominal["torque"], np.ones((1, 10)))
    assert hobby.factor("offset").unit == "deg" and hobby.factor("latency").unit == "ms"
    assert hobby.factor("offset").side == "control" and hobby.factor("torque").side == "model"
    assert all(f.source for f in hobby.factors)


def test_the_paper_model_draws_todays_floors_point_for_point():
    from mjx_gait.uncertainty import qmc_floors

    for seed in (0, 3):
        np.testing.assert_array_equal(em.load("paper").sample(64, seed),
                                      qmc_floors(64, [0.1, 0.1], [0.01, 0.01], seed))  # fmt: skip


def test_samples_have_the_stated_moments_in_every_column():
    model = em.load("hobby")
    X = model.sample(4096, seed=1)
    assert X.shape == (4096, model.D)
    std = model.std
    np.testing.assert_allclose(X.mean(0), model.mean, atol=1e-3 * std.max(), rtol=0)
    assert np.all(np.abs(X.mean(0) - model.mean) <= 0.01 * std)
    np.testing.assert_allclose(X.std(0), std, rtol=0.01)
    lat = X[:, model.slices()["latency"]]
    assert lat.min() >= 0 and lat.max() <= 10
    # quasi-random in every dimension: each column's empirical CDF is near-uniform
    from scipy.stats import norm

    sl = model.slices()["offset"]
    u = np.sort(norm.cdf(X[:, sl] / 0.5), axis=0)
    grid = (np.arange(1, 4097) - 0.5)[:, None] / 4096
    assert np.max(np.abs(u - grid)) < 5e-3  # i.i.d. draws would give ~2e-2


def test_samples_are_reproducible_and_prefix_consistent():
    model = em.load("hobby")
    a, b = model.sample(256, seed=7), model.sample(256, seed=7)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(model.sample(64, seed=7), a[:64])
    assert not np.allclose(model.sample(256, seed=8), a)


def test_scaling_reuses_the_draws_and_is_monotone():
    model = em.load("hobby")
    nom = model.nominal
    dev = [np.abs(model.sample(512, 2, scale=s) - nom) for s in (0.0, 0.5, 1.0, 2.0)]
    np.testing.assert_array_equal(dev[0], 0.0)
    for small, large in zip(dev[:-1], dev[1:], strict=True):
        assert np.all(large >= small)
    np.testing.assert_allclose(model.sample(512, 2, scale=2.0).std(0),
                               2 * model.sample(512, 2).std(0), rtol=1e-9)  # fmt: skip
    # scaled(groups) is sample(scale=groups) on the same draws; other groups untouched
    only = model.scaled({"offset": 3.0})
    X1, X3 = model.sample(256, 5), only.sample(256, 5)
    np.testing.assert_allclose(X3, model.sample(256, 5, scale={"offset": 3.0}), rtol=1e-12)
    sl = model.slices()["offset"]
    np.testing.assert_allclose(X3[:, sl], 3 * X1[:, sl], rtol=1e-12)
    np.testing.assert_array_equal(np.delete(X3, np.r_[sl], 1), np.delete(X1, np.r_[sl], 1))
    np.testing.assert_allclose(only.std[sl], 1.5)
    wide = model.widened(1.5)
    np.testing.assert_allclose(wide.std, 1.5 * model.std)
    np.testing.assert_allclose(wide.nominal, model.nominal)
    lat = wide.factor("latency").params
    assert lat["low"][0] == 0.0 and lat["high"][0] == 15.0  # about the nominal 0 ms
    with pytest.raises(ValueError, match="unknown group"):
        model.scaled({"offsets": 2.0})
    with pytest.raises(ValueError, match=">= 0"):
        model.sample(4, scale=-1.0)


def test_values_are_clipped_to_the_valid_range():
    model = em.load("hobby")
    X = model.sample(1024, 0, scale=20.0)  # stiffness N(1, 2²): many draws below 0
    ks = X[:, model.slices()["stiffness"]]
    assert ks.min() == pytest.approx(0.01) and np.all(ks >= 0.01)
    assert np.all(X[:, model.slices()["latency"]] >= 0)


def test_distance_orders_the_extreme_samples_first():
    model = em.load("hobby")
    X = model.sample(2048, 0)
    d = model.distance(X)
    assert np.mean(d**2) == pytest.approx(model.D, rel=0.02)  # E Σ z² = D
    order = np.argsort(-d)
    z = (X - model.mean) / model.std
    assert np.sum(z[order[0]] ** 2) == pytest.approx(d.max() ** 2)
    assert model.distance(model.mean[None])[0] == 0.0
    # a zero-spread column does not count
    held = model.scaled({"offset": 0.0})
    Xh = held.sample(16, 0)
    assert np.all(np.isfinite(held.distance(Xh)))


def test_round_trip_through_a_json_file(tmp_path):
    model = em.load("hobby")
    path = tmp_path / "mine.json"
    path.write_text(json.dumps(model.to_dict()))
    back = em.load(path)
    np.testing.assert_array_equal(back.sample(32, 4), model.sample(32, 4))
    assert back.columns == model.columns and back.name == "hobby"


def test_a_toml_file_with_per_servo_values(tmp_path):
    path = tmp_path / "robot.toml"
    path.write_text(
        'name = "robot"\n[offset]\ndistribution = "normal"\nmean = 0.0\n'
        "sigma = [0.5, 0.5, 0.25, 0.5, 0.5, 0.5, 0.5, 0.25, 0.5, 0.5]\n"
    )
    model = em.load(str(path))
    assert model.D == 10 and model.name == "robot"
    assert model.std[2] == 0.25 and model.std[0] == 0.5


BAD = [
    ('[friction]\ndistribution = "cauchy"\nmean = 0.1\nsigma = 0.01\n', "unknown distribution"),
    ('[friction]\ndistribution = "normal"\nmean = 0.1\nsigma = -0.01\n', "sigma must be >= 0"),
    ('[offset]\ndistribution = "normal"\nmean = 0.0\nsigma = [0.5, 0.5, 0.5]\n',
     "sigma has 3 values, the factor has size 10"),
    ('[offset]\ndistribution = "normal"\nmean = 0.0\nsigma = 0.5\nsize = 3\n', "size is 10"),
    ('[offset]\ndistribution = "normal"\nmean = 0.0\nsigma = 0.5\nunit = "rad"\n',
     "unit is 'deg'"),
    ('[frction]\ndistribution = "normal"\nmean = 0.1\nsigma = 0.01\n', "unknown factor"),
    ('[friction]\ndistribution = "normal"\nmean = 0.1\n', "missing sigma"),
    ('[friction]\ndistribution = "normal"\nmean = 0.1\nsigma = 0.01\nsgima = 1\n',
     "unknown key"),
    ('[latency]\ndistribution = "uniform"\nlow = 10.0\nhigh = 0.0\n', "low <= high"),
    ('[friction]\ndistribution = "normal"\nmean = "a"\nsigma = 0.01\n', "must be a number"),
    ("[friction\n", "not valid TOML"),
    ('name = "x"\n', "no factors"),
    ('colour = "red"\n[friction]\ndistribution = "normal"\nmean = 0.1\nsigma = 0.01\n',
     "unknown key 'colour'"),
    ('[restitution]\ndistribution = "normal"\nmean = 1.5\nsigma = 0.01\n', "outside the valid"),
    ('[friction]\ndistribution = "normal"\nmean = 0.1\nsigma = 0.05\n', "2.3% of its draws"),
    ('[latency]\ndistribution = "uniform"\nlow = -1.0\nhigh = 9.0\n', "10.0% of its draws"),
]  # fmt: skip


@pytest.mark.parametrize("text,match", BAD)
def test_bad_files_give_one_line_errors(tmp_path, text, match):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ValueError, match=match) as e:
        em.load(path)
    assert "\n" not in str(e.value) and str(path) in str(e.value)


def test_bad_names_give_one_line_errors(tmp_path):
    for spec, match in (("hobbby", "not a preset"), (tmp_path / "none.toml", "not found"),
                        (3, "preset name or a file")):  # fmt: skip
        with pytest.raises(ValueError, match=match) as e:
            em.load(spec)
        assert "\n" not in str(e.value)
    bad = tmp_path / "bad.json"
    bad.write_text("{")
    with pytest.raises(ValueError, match="not valid JSON"):
        em.load(bad)


def test_import_is_cheap():
    import subprocess
    import sys

    code = (
        "import sys\nfrom mjx_gait import errormodel as em\nem.load('hobby').sample(8)\n"
        "print('jax' in sys.modules, 'mujoco' in sys.modules, 'SALib' in sys.modules)"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["False", "False", "False"]


def test_only_holds_the_other_groups_at_their_nominal():
    model = em.load("hobby")
    alone = model.only("offset")
    X, X1 = alone.sample(128, 3), model.sample(128, 3)
    sl = model.slices()["offset"]
    np.testing.assert_array_equal(X[:, sl], X1[:, sl])
    rest = np.delete(X, np.r_[sl], 1)
    np.testing.assert_array_equal(rest, np.broadcast_to(np.delete(model.nominal, np.r_[sl]),
                                                        rest.shape))  # fmt: skip
    assert alone.varying() == ("offset",)
    with pytest.raises(ValueError, match="no factor"):
        model.only("offsets")


def test_random_samples_are_independent_draws_of_each_distribution():
    """``random``: for ``paper``, the same numbers as ``uncertainty.sample_parameters`` (the
    validation's floors before error models); for ``hobby``, each column's moments and the
    latency's range; ``scale`` multiplies the deviations from the nominal."""
    from mjx_gait import uncertainty as unc
    from mjx_gait.params import FLOOR

    paper = em.load("paper")
    np.testing.assert_array_equal(
        paper.random(512, 11), unc.sample_parameters(512, [0.1, 0.1], [0.01, 0.01], 11, FLOOR)
    )
    hobby = em.load("hobby")
    X = hobby.random(8192, 3)
    assert X.shape == (8192, hobby.D)
    # 5 standard errors a column: over 34 columns a false failure has probability 2e-5
    # (friction sits at 4.2 for this seed, 4.2 being the largest of 40 seeds × 34 columns)
    assert np.all(np.abs(X.mean(axis=0) - hobby.mean) < 5 * hobby.std / np.sqrt(8192))
    np.testing.assert_allclose(X.std(axis=0), hobby.std, rtol=0.05)
    lat = X[:, hobby.columns.index("latency")]
    assert 0 <= lat.min() < 0.05 and 9.95 < lat.max() <= 10.0
    np.testing.assert_array_equal(hobby.random(16, 3), X[:16])  # same seed, same draws
    half = hobby.random(8192, 3, scale={"offset": 0.5})
    sl = hobby.slices()["offset"]
    np.testing.assert_allclose(half[:, sl], 0.5 * X[:, sl], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(np.delete(half, np.r_[sl], axis=1),
                                  np.delete(X, np.r_[sl], axis=1))  # fmt: skip
    assert not np.array_equal(hobby.random(16, 4), X[:16])


def test_with_floor_replaces_the_floor_and_keeps_the_rest():
    hobby = em.load("hobby")
    moved = hobby.with_floor([0.2, 0.3], [0.02, 0.0])
    mean, sigma = moved.floor()
    np.testing.assert_array_equal(mean, [0.2, 0.3])
    np.testing.assert_array_equal(sigma, [0.02, 0.0])
    assert moved.columns == hobby.columns and moved.factor("offset") == hobby.factor("offset")
    assert em.load("paper").floor_only and not hobby.floor_only
    assert hobby.only("friction", "restitution").floor_only
    no_floor = em.ErrorModel(tuple(f for f in hobby.factors if f.name != "friction"), "x")
    with pytest.raises(ValueError, match="needs the floor factors friction and restitution"):
        no_floor.floor()
