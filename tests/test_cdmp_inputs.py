"""Every bad CDMP input gets an InputError (or SchemaError) that names it."""

import json

import numpy as np
import pytest

from lfdia_drake.common import rotations as rot
from lfdia_drake.cdmp import CartesianDmp
from lfdia_drake.cdmp.json_io import load_cdmp, save_cdmp
from lfdia_drake.common.errors import InputError, LfdiaError, SchemaError
from tests.cdmp_fixtures import wavy_demo


@pytest.fixture(scope="module")
def demo():
    return wavy_demo(5.0)


@pytest.fixture(scope="module")
def dmp(demo):
    t, p, q = demo
    return CartesianDmp.fit(t, p, q, n_basis=20, stiffness=100)


@pytest.mark.parametrize("kwargs, match", [
    ({"n_basis": 0}, "n_basis"),
    ({"n_basis": 2.5}, "n_basis"),
    ({"stiffness": -1.0}, "stiffness"),
    ({"stiffness": [1.0, 2.0, 3.0]}, "stiffness"),
    ({"alpha_s": 0.0}, "alpha_s"),
    ({"weights_method": "magic"}, "weights_method"),
    ({"differentiation": "magic"}, "differentiation"),
])
def test_bad_fit_parameters(demo, kwargs, match):
    t, p, q = demo
    args = dict(n_basis=10, stiffness=100)
    args.update(kwargs)
    with pytest.raises(InputError, match=match):
        CartesianDmp.fit(t, p, q, **args)


def test_bad_fit_arrays(demo):
    t, p, q = demo
    with pytest.raises(InputError, match="positions must have shape"):
        CartesianDmp.fit(t, p[:-1], q, n_basis=10, stiffness=100)
    with pytest.raises(InputError, match=r"quaternions must have shape"):
        CartesianDmp.fit(t, p, q[:, :3], n_basis=10, stiffness=100)
    bad = p.copy()
    bad[17, 1] = np.nan
    with pytest.raises(InputError, match="positions has NaN or inf at sample 17"):
        CartesianDmp.fit(t, bad, q, n_basis=10, stiffness=100)
    tt = t.copy()
    tt[40] = tt[39]
    with pytest.raises(InputError, match="strictly increasing; sample 40"):
        CartesianDmp.fit(tt, p, q, n_basis=10, stiffness=100)
    qq = q.copy()
    qq[5] *= 1.5
    with pytest.raises(InputError, match="sample 5 has norm 1.5"):
        CartesianDmp.fit(t, p, qq, n_basis=10, stiffness=100)
    with pytest.raises(InputError, match="at least"):
        CartesianDmp.fit(t[:3], p[:3], q[:3], n_basis=10, stiffness=100)


@pytest.mark.parametrize("kwargs, match", [
    ({"dt": 0.0}, "dt"),
    ({"dt": -0.01}, "dt"),
    ({"dt": 0.01, "tau": 0.0}, "tau"),
    ({"dt": 0.01, "duration": float("nan")}, "duration"),
    ({"dt": 0.01, "p_goal": [1.0, 2.0]}, "p_goal"),
    ({"dt": 0.01, "q_goal": [1.0, 0.0, 0.0, 0.5]}, "q_goal"),
    ({"dt": 0.01, "q_start": [0.0, 0.0, 0.0, 0.0]}, "q_start"),
    ({"dt": 0.01, "method": "rk45"}, "method"),
])
def test_bad_rollout_arguments(dmp, kwargs, match):
    with pytest.raises(InputError, match=match):
        dmp.rollout(**kwargs)


def test_bad_coupling_output(dmp):
    with pytest.raises(InputError, match="coupling must return"):
        dmp.rollout(dt=0.1, coupling=lambda s: np.zeros(6))
    with pytest.raises(InputError, match="non-finite"):
        dmp.rollout(dt=0.1, coupling=lambda s: (np.full(6, np.inf), np.zeros(6)))


def test_json_round_trip_reproduces_rollout(dmp, tmp_path):
    path = save_cdmp(tmp_path / "m.json", dmp)
    loaded = load_cdmp(path)
    a = dmp.rollout(dt=0.01, p_goal=[0.5, 0.1, 0.3])
    b = loaded.rollout(dt=0.01, p_goal=[0.5, 0.1, 0.3])
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.quaternions, b.quaternions)
    data = json.loads(path.read_text())
    assert data["schema"] == {"name": "cdmp", "version": 1}


def test_json_errors(dmp, tmp_path):
    path = save_cdmp(tmp_path / "m.json", dmp)
    data = json.loads(path.read_text())
    for mutate, match in [
        (lambda d: d.update(schema={"name": "cdmp", "version": 99}), "version 99"),
        (lambda d: d.update(schema={"name": "task", "version": 1}), "expected name 'cdmp'"),
        (lambda d: d.pop("weights"), "missing field 'weights'"),
        (lambda d: d.update(weights=[[1.0, 2.0]]), r"weights\[0\] = \[1.0, 2.0\]: .* is too short"),
    ]:
        d = json.loads(json.dumps(data))
        mutate(d)
        bad = tmp_path / "bad.json"
        bad.write_text(json.dumps(d))
        with pytest.raises(SchemaError, match=match):
            load_cdmp(bad)
    (tmp_path / "junk.json").write_text("{not json")
    with pytest.raises(SchemaError, match="not valid JSON"):
        load_cdmp(tmp_path / "junk.json")
    with pytest.raises(LfdiaError, match="not found"):
        load_cdmp(tmp_path / "missing.json")


def test_save_is_atomic_and_leaves_no_partial_file(dmp, tmp_path):
    target = tmp_path / "m.json"
    target.write_text("previous content")
    dmp.weights[0, 0] = np.nan  # not representable in strict JSON
    try:
        with pytest.raises(ValueError):
            save_cdmp(target, dmp)
    finally:
        dmp.weights[0, 0] = 0.0
    assert target.read_text() == "previous content"
    assert [p.name for p in tmp_path.iterdir()] == ["m.json"]


def test_rotation_helpers_reject_bad_shapes():
    with pytest.raises(InputError, match="shape"):
        rot.make_continuous(np.zeros((3, 3)))
    with pytest.raises(InputError, match="zero norm"):
        rot.normalize([0, 0, 0, 0])


def test_chunked_fits_equal_the_one_shot_normal_equations(monkeypatch):
    from lfdia_drake.cdmp import basis as B

    rng = np.random.default_rng(7)
    s = np.sort(rng.uniform(0.001, 1.0, 3000))
    f = rng.normal(size=(3000, 6))
    rbf = B.RbfBasis(60)
    phi = rbf.features(s)  # the dense formula, independent of the chunking
    gram = phi.T @ phi
    gram[np.diag_indices_from(gram)] += 1e-10 * np.trace(gram) / len(gram)
    w_dense = np.linalg.solve(gram, phi.T @ f)
    psi_num = np.exp(-rbf.widths * (s[:, None] - rbf.centers) ** 2)
    w_lwr = (psi_num * s[:, None]).T @ f / ((psi_num * (s * s)[:, None]).sum(axis=0))[:, None]
    monkeypatch.setattr(B, "FIT_CHUNK_SAMPLES", 257)
    np.testing.assert_allclose(B.fit_weights_lstsq(rbf, s, f), w_dense, rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(B.fit_weights_lwr(rbf, s, f), w_lwr, rtol=1e-8, atol=1e-10)


def test_too_many_basis_functions_are_refused_with_the_cap():
    from lfdia_drake.cdmp.basis import MAX_BASIS

    t = np.linspace(0, 1, 50)
    with pytest.raises(InputError, match=f"n_basis = 5000 exceeds the cap of {MAX_BASIS}"):
        CartesianDmp.fit(t, np.c_[t, t, t], np.tile([1.0, 0, 0, 0], (50, 1)), n_basis=5000, stiffness=100)
