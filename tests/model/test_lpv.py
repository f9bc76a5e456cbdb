"""Tests of AffineLpvModel (lpv.py): validation and the numbers it returns.

Reference values are written out by hand from the definition
``M(rho) = M0 + sum_j rho_j M_j`` on small matrices.
"""

import json

import numpy as np
import pytest

from drake_sparse.model.lpv import AffineLpvModel, LtiMatrices

# A 2-state, 3-input, 2-parameter model with integer entries, so every
# expected value below is exact.
A0 = np.array([[0.0, 1.0], [-2.0, -3.0]])
A1 = np.array([[0.0, 0.0], [-1.0, 0.0]])
A2 = np.array([[0.0, 0.0], [0.0, -1.0]])
BU = np.array([[0.0, 1.0, 2.0], [1.0, 0.0, -1.0]])
BU1 = np.array([[0.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
BW = np.array([[0.0], [1.0]])
CZ = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]])
DU = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [1.0, 2.0, 3.0]])
DW = np.zeros((3, 1))


def _kwargs(**overrides):
    kw = dict(
        A=[A0, A1, A2],
        Bu=[BU, BU1, np.zeros_like(BU)],
        Bw=BW,
        Cz=CZ,
        Du=DU,
        Dw=DW,
        rho_lower=[0.0, -2.0],
        rho_upper=[1.0, 3.0],
        parameter_names=["a", "b"],
        name="toy",
    )
    kw.update(overrides)
    return kw


@pytest.fixture
def model():
    return AffineLpvModel(**_kwargs())


def test_shapes_and_properties(model):
    assert (model.nx, model.nu, model.nw, model.nz) == (2, 3, 1, 3)
    assert model.num_params == 2
    assert model.A.shape == (3, 2, 2)
    assert model.Bw.shape == (3, 2, 1)
    # A constant matrix gets zero coefficients for every parameter.
    np.testing.assert_array_equal(model.Bw[1:], 0.0)
    assert not model.is_lti
    assert model.depends_on_parameter("A")
    assert model.depends_on_parameter("Bu")
    assert not model.depends_on_parameter("Cz")
    assert model.parameter_names == ("a", "b")
    assert model.A.flags.writeable is False
    assert model.rho_upper.flags.writeable is False


def test_vertices(model):
    # itertools.product order over (lower, upper) of each parameter.
    np.testing.assert_array_equal(
        model.vertices(), [[0.0, -2.0], [0.0, 3.0], [1.0, -2.0], [1.0, 3.0]]
    )


def test_evaluate(model):
    rho = [0.5, 2.0]
    frozen = model.evaluate(rho)
    assert isinstance(frozen, LtiMatrices)
    # A0 + 0.5 A1 + 2 A2 and BU + 0.5 BU1, by hand.
    np.testing.assert_array_equal(frozen.A, [[0.0, 1.0], [-2.5, -5.0]])
    np.testing.assert_array_equal(
        frozen.Bu, [[0.0, 1.0, 2.0], [1.0, 0.5, -1.0]]
    )
    np.testing.assert_array_equal(frozen.Bw, BW)
    np.testing.assert_array_equal(frozen.Cz, CZ)
    np.testing.assert_array_equal(frozen.Du, DU)
    np.testing.assert_array_equal(frozen.Dw, DW)
    # Outside the box is allowed (for analysis).
    np.testing.assert_array_equal(
        model.frozen([10.0, 0.0]).A, [[0.0, 1.0], [-12.0, -3.0]]
    )


def test_closed_loop(model):
    K = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    Acl, Bw, Ccl, Dw = model.evaluate([0.0, 0.0]).closed_loop(K)
    # A0 + BU K and CZ + DU K, by hand.
    np.testing.assert_array_equal(Acl, [[2.0, 4.0], [-2.0, -4.0]])
    np.testing.assert_array_equal(Ccl, [[1.0, 0.0], [0.0, 1.0], [4.0, 5.0]])
    np.testing.assert_array_equal(Bw, BW)
    np.testing.assert_array_equal(Dw, DW)
    with pytest.raises(ValueError, match="K must have shape"):
        model.evaluate([0.0, 0.0]).closed_loop(np.ones((2, 2)))


def test_select_actuators(model):
    sub = model.select_actuators([2, 0])
    assert sub.nu == 2 and sub.nx == 2 and sub.num_params == 2
    np.testing.assert_array_equal(sub.Bu[0], BU[:, [2, 0]])
    np.testing.assert_array_equal(sub.Bu[1], BU1[:, [2, 0]])
    np.testing.assert_array_equal(sub.Du[0], DU[:, [2, 0]])
    np.testing.assert_array_equal(sub.A, model.A)
    np.testing.assert_array_equal(sub.Bw, model.Bw)
    np.testing.assert_array_equal(sub.rho_upper, model.rho_upper)
    assert sub.parameter_names == model.parameter_names
    assert sub.name == "toy"
    np.testing.assert_array_equal(
        sub.evaluate([1.0, 0.0]).Bu, [[2.0, 0.0], [-1.0, 1.0]]
    )
    for bad in ([3], [-1], [0, 0]):
        with pytest.raises(ValueError, match="actuators"):
            model.select_actuators(bad)


def test_contains_check_rho_and_sample(model):
    assert model.contains([0.5, 0.0])
    assert model.contains([1.0, 3.0])
    assert not model.contains([1.1, 0.0])
    assert model.contains([1.1, 0.0], tol=0.2)
    with pytest.raises(ValueError, match="rho must have 2 entries"):
        model.evaluate([0.5])
    with pytest.raises(ValueError, match="rho has non-finite"):
        model.evaluate([np.nan, 0.0])
    s = model.sample(200, seed=3)
    assert s.shape == (200, 2)
    assert np.all(s >= model.rho_lower) and np.all(s <= model.rho_upper)
    np.testing.assert_array_equal(s, model.sample(200, seed=3))


def test_lti_model():
    lti = AffineLpvModel(A=A0, Bu=BU, Bw=BW, Cz=CZ, Du=DU, Dw=DW)
    assert lti.num_params == 0 and lti.is_lti
    assert lti.vertices().shape == (1, 0)
    assert lti.sample(4).shape == (4, 0)
    np.testing.assert_array_equal(lti.evaluate().A, A0)
    assert lti.parameter_names == ()


def test_dict_round_trip(model):
    d = json.loads(json.dumps(model.to_dict()))
    back = AffineLpvModel.from_dict(d)
    for name in ("A", "Bu", "Bw", "Cz", "Du", "Dw"):
        np.testing.assert_array_equal(getattr(back, name), getattr(model, name))
    np.testing.assert_array_equal(back.rho_lower, model.rho_lower)
    np.testing.assert_array_equal(back.rho_upper, model.rho_upper)
    assert back.parameter_names == model.parameter_names
    assert back.name == model.name


# --- Bad input: each names the argument -------------------------------------


@pytest.mark.parametrize(
    "overrides, match",
    [
        (dict(A=np.ones((2, 3))), "A must be square"),
        (dict(Bu=np.ones((3, 3))), "Bu must have shape"),
        (dict(Bw=np.ones((3, 1))), "Bw must have shape"),
        (dict(Cz=np.ones((3, 3))), "Cz must have shape"),
        (dict(Du=np.ones((3, 2))), "Du must have shape"),
        (dict(Dw=np.ones((2, 1))), "Dw must have shape"),
        (dict(A=[A0, A1]), "A has 2 coefficient matrices"),
        (dict(A=[A0, A1, np.eye(3)]), "A: the coefficient matrices"),
        (dict(Bw=np.ones(2)), "Bw must be a 2-D matrix"),
        (dict(Cz=None), "Cz is required"),
        (dict(Du=[["a", "b", "c"]] * 3), "Du must hold real numbers"),
    ],
)
def test_bad_shapes(overrides, match):
    with pytest.raises(ValueError, match=match):
        AffineLpvModel(**_kwargs(**overrides))


@pytest.mark.parametrize(
    "overrides, match",
    [
        (dict(A=[A0, A1 * np.nan, A2]), "A has non-finite"),
        (dict(Bu=np.full((2, 3), np.inf)), "Bu has non-finite"),
        (dict(Dw=np.full((3, 1), -np.inf)), "Dw has non-finite"),
        (dict(rho_upper=[1.0, np.inf]), "rho_lower and rho_upper"),
        (dict(rho_lower=[np.nan, 0.0]), "rho_lower and rho_upper"),
    ],
)
def test_non_finite_entries(overrides, match):
    with pytest.raises(ValueError, match=match):
        AffineLpvModel(**_kwargs(**overrides))


@pytest.mark.parametrize(
    "lower, upper, match",
    [
        ([0.0, 1.0], [1.0, 1.0], r"rho_lower\[1\] = 1.0 is not below"),
        ([2.0, -2.0], [1.0, 3.0], r"rho_lower\[0\] = 2.0 is not below"),
        ([0.0], [1.0, 3.0], "rho_lower has 1 entries but rho_upper has 2"),
    ],
)
def test_empty_or_inverted_box(lower, upper, match):
    with pytest.raises(ValueError, match=match):
        AffineLpvModel(**_kwargs(rho_lower=lower, rho_upper=upper))


def test_bad_names():
    with pytest.raises(ValueError, match="parameter_names has 1 names"):
        AffineLpvModel(**_kwargs(parameter_names=["a"]))
    m = AffineLpvModel(**_kwargs())
    with pytest.raises(ValueError, match="name must be one of"):
        m.depends_on_parameter("B")
