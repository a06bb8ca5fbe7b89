"""Training data, fits and models: closed forms, round trips, scikit-learn, error paths."""

import numpy as np
import pytest

import regcloth


def exact_coefficients(k, c, dt, m=1.0):
    """The semi-implicit Euler map of a 1D spring: [intercept, e, v] rows of [de, dv]."""
    return np.array([[0.0, -k * dt * dt / m, dt * (1.0 - c * dt / m)], [0.0, -k * dt / m, -c * dt / m]])


def test_generate_returns_arrays_of_the_reference_spring():
    d = regcloth.generate(stiffness=500.0, stretches=[-0.2, 0.3], steps=100)
    assert d["X"].shape == d["Y"].shape == (200, 2)
    assert np.array_equal(d["X"][:, 0], d["e"]) and np.array_equal(d["Y"][:, 1], d["dv"])
    assert d["training"]["stiffness"] == 500.0 and d["training"]["stretches"] == [-0.2, 0.3]
    assert d["e"][0] == pytest.approx(-0.2) and d["e"][100] == pytest.approx(0.3) and d["v"][0] == 0.0
    # Each sample is one step of the exact map.
    beta = exact_coefficients(500.0, 1.0, 0.01)
    predicted = d["X"] @ beta[:, 1:].T
    assert np.allclose(predicted, d["Y"], rtol=0, atol=1e-14)
    many = regcloth.generate(stiffness=[100.0, 250.0], steps=10)
    assert [x["training"]["stiffness"] for x in many] == [100.0, 250.0]


def test_fit_recovers_the_exact_map():
    d = regcloth.generate(stiffness=750.0)
    model = regcloth.fit(d["X"], d["Y"], training=d["training"])
    assert np.allclose(model.coefficients, exact_coefficients(750.0, 1.0, 0.01), rtol=0, atol=1e-12)
    assert model.learnt_stiffness == pytest.approx(750.0, rel=1e-12)
    assert model.learnt_damping == pytest.approx(1.0, rel=1e-9)
    assert model.metrics["samples"] == 3000 and model.metrics["dv"]["r2"] == pytest.approx(1.0)
    assert model.dt == 0.01 and model.kind == "linear"
    svd = regcloth.fit(d["X"], d["Y"], training=d["training"], solver="svd", scale_columns=False)
    assert np.allclose(svd.coefficients, model.coefficients, rtol=0, atol=1e-12)


def test_predict_is_the_affine_map():
    d = regcloth.generate(stiffness=100.0, noise=1e-4, seed=3)
    model = regcloth.fit(d["X"], d["Y"], training=d["training"])
    c = model.coefficients
    X = np.random.default_rng(0).normal(size=(50, 2))
    expected = X @ c[:, 1:].T + c[:, 0]
    assert np.allclose(model.predict(X), expected, rtol=1e-14, atol=1e-16)
    assert model.predict(X.astype(np.float32)).dtype == np.float64


def test_save_load_round_trip_is_exact(tmp_path):
    d = regcloth.generate(stiffness=250.0, noise=1e-3, seed=7)
    model = regcloth.fit(d["X"], d["Y"], training=d["training"])
    path = tmp_path / "model.json"
    model.save(path)
    back = regcloth.Model.load(path)
    assert np.array_equal(back.coefficients, model.coefficients)
    assert back.training == model.training and back.metrics == model.metrics
    assert regcloth.Model.from_json(model.to_json()).metrics == model.metrics


def test_linear_model_from_coefficients_runs_like_the_fitted_one():
    d = regcloth.generate(stiffness=100.0)
    fitted = regcloth.fit(d["X"], d["Y"], training=d["training"])
    rebuilt = regcloth.Model.linear(fitted.coefficients, training=d["training"])
    c = fitted.coefficients
    split = regcloth.Model.linear(c[:, 1:], intercept=c[:, 0], training=d["training"])
    assert np.array_equal(rebuilt.coefficients, c) and np.array_equal(split.coefficients, c)
    assert rebuilt.metrics["dv"]["rms"] == pytest.approx(fitted.metrics["dv"]["rms"], abs=1e-15)
    scene = regcloth.load_scene("paper-cloth-5")
    runs = [regcloth.Simulation(scene, model=m, assembly="averaged").record(20) for m in (fitted, rebuilt, split)]
    assert np.array_equal(runs[0], runs[1]) and np.array_equal(runs[0], runs[2])


def test_scikit_learn_fit_runs_in_the_simulator():
    linear_model = pytest.importorskip("sklearn.linear_model")
    d = regcloth.generate(stiffness=250.0, noise=1e-5, seed=1)
    reg = linear_model.LinearRegression().fit(d["X"], d["Y"])
    model = regcloth.Model.linear(reg.coef_, intercept=reg.intercept_, training=d["training"])
    ours = regcloth.fit(d["X"], d["Y"], training=d["training"])
    # Both solve the same least-squares problem: the same coefficients to rounding.
    assert np.allclose(model.coefficients, ours.coefficients, rtol=1e-9, atol=1e-13)
    assert model.learnt_stiffness == pytest.approx(250.0, rel=1e-3)
    scene = regcloth.load_scene("paper-cloth-5")
    a = regcloth.Simulation(scene, model=model, assembly="averaged").record(30)
    b = regcloth.Simulation(scene, model=ours, assembly="averaged").record(30)
    assert np.isfinite(a).all() and np.allclose(a, b, rtol=0, atol=1e-8)
    assert not np.array_equal(a[-1], a[0]), "the cloth moved"


@pytest.mark.parametrize(
    "call, error, message",
    [
        (lambda: regcloth.generate(stiffness=-1.0), ValueError, "invalid stiffness = -1: must be a positive finite number"),
        (lambda: regcloth.generate(stiffness=[100.0, 100.0]), ValueError, "invalid stiffness[1] = 100: is listed twice"),
        (lambda: regcloth.generate(steps=0), ValueError, "invalid steps = 0: must be at least 1"),
        (lambda: regcloth.generate(stretches=[]), ValueError, "invalid stretches = []"),
        (lambda: regcloth.generate(stretches=[-2.0]), ValueError, "invalid stretches[0] = -2"),
        (lambda: regcloth.fit(np.zeros((5, 3)), np.zeros((5, 2))), ValueError, "invalid X = an array of shape (5, 3)"),
        (lambda: regcloth.fit(np.zeros((5, 2)), np.zeros((4, 2))), ValueError, "invalid Y = an array of shape (4, 2)"),
        (lambda: regcloth.fit(np.ones((5, 2)), np.ones((5, 2))), ValueError, "rank-deficient"),
        (lambda: regcloth.fit(np.zeros((5, 2)), np.zeros((5, 2)), regressor="mlp"), ValueError, "invalid regressor = mlp"),
        (lambda: regcloth.fit(np.zeros((5, 2)), np.zeros((5, 2)), solver="lu"), ValueError, "invalid solver = lu: expected qr or svd"),
        (lambda: regcloth.fit(np.zeros((5, 2)), np.zeros((5, 2)), rcond=2.0), ValueError, "invalid rcond = 2"),
        (lambda: regcloth.fit(np.zeros((5, 2)), np.zeros((5, 2)), training={"dtt": 1}), ValueError, 'invalid training = "dtt": unknown key'),
        (lambda: regcloth.fit(np.zeros((5, 2)), np.zeros((5, 2)), training={"dt": -1.0}), ValueError, "invalid dt = -1"),
        (lambda: regcloth.Model.linear(np.zeros((3, 3))), ValueError, "invalid coefficients = an array of shape (3, 3)"),
        (lambda: regcloth.Model.linear(np.zeros((2, 3)), intercept=[0, 0]), ValueError, "leave intercept out"),
        (lambda: regcloth.Model.linear(np.full((2, 2), np.nan)), ValueError, "invalid coefficients[0][1] = NaN"),
        (lambda: regcloth.Model.load("no/such/model.json"), FileNotFoundError, "no/such/model.json"),
        (lambda: regcloth.Model.from_json("{}"), ValueError, "format"),
        (lambda: regcloth.Model.linear(np.zeros((2, 2))).predict(np.zeros(4)), ValueError, "invalid X = an array of shape (4,): must be a 2-dimensional array of numbers"),
        (lambda: regcloth.fit("abc", np.zeros((5, 2))), ValueError, "invalid X = 'abc': must be a 2-dimensional array of numbers"),
    ],
)
def test_learning_errors(call, error, message):
    with pytest.raises(error) as e:
        call()
    assert message in str(e.value)


def test_predict_checks_the_shape():
    model = regcloth.Model.linear(np.zeros((2, 2)))
    with pytest.raises(ValueError, match=r"invalid X = an array of shape \(4, 3\)"):
        model.predict(np.zeros((4, 3)))
