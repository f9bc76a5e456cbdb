"""The vocabulary module: norm names, actuator sets, the design spec."""

import math

import numpy as np
import pytest
from pydrake.common.yaml import yaml_load_typed

from drake_sparse import (
    NORMS,
    DesignSpec,
    design_sparse_actuators,
    validate_actuators,
    validate_norm,
)


def test_norms_and_validate_norm():
    assert NORMS == ("hinf", "h2")
    assert validate_norm("h2") == "h2"
    for bad in ("H2", "hinfinity", None, 2):
        with pytest.raises(ValueError, match=r"norm must be one of"):
            validate_norm(bad)
    with pytest.raises(ValueError, match="^spec.norm must"):
        validate_norm("l1", name="spec.norm")


def test_validate_actuators():
    assert validate_actuators([4, 0, 2], 5) == [0, 2, 4]
    assert validate_actuators(np.array([3, 1]), 5, sort=False) == [3, 1]
    # Integral floats (from JSON) are indices; bools and fractions are not.
    assert validate_actuators([2.0, 1], 5) == [1, 2]
    assert validate_actuators([], 5) == []
    assert validate_actuators([7], None) == [7]
    for bad, match in (
        ([True], "sequence of 0-based ints"),
        ([1.5], "sequence of 0-based ints"),
        (["1"], "sequence of 0-based ints"),
        (3, "sequence of 0-based ints"),
        ([5], "below nu = 5"),
        ([-1], "below nu = 5"),
        ([1, 1], "repeated entries"),
    ):
        with pytest.raises(ValueError, match=match):
            validate_actuators(bad, 5, name="active")


def test_design_spec_validation_names_the_field():
    DesignSpec().validate()
    DesignSpec(gamma_ub=math.inf, actuators=[0, 2]).validate(nu=3)
    for kwargs, field in (
        (dict(norm="l2"), "DesignSpec.norm"),
        (dict(gamma0=0.0), "DesignSpec.gamma0"),
        (dict(gamma0=math.inf), "DesignSpec.gamma0"),
        (dict(gamma_ub=-1.0), "DesignSpec.gamma_ub"),
        (dict(scheduled=1), "DesignSpec.scheduled"),
        (dict(actuators=[0, 3]), "DesignSpec.actuators"),
        (dict(eps=0.0), "DesignSpec.eps"),
        (dict(max_iterations=0), "DesignSpec.max_iterations"),
        (dict(tol=-1e-3), "DesignSpec.tol"),
        (dict(prune_threshold=math.nan), "DesignSpec.prune_threshold"),
        (dict(solver=""), "DesignSpec.solver"),
    ):
        with pytest.raises(ValueError, match=f"^{field}"):
            DesignSpec(**kwargs).validate(nu=3)


def test_design_spec_from_yaml_and_into_the_design_functions(
    two_oscillators_model,
):
    spec = yaml_load_typed(
        schema=DesignSpec,
        data=(
            "norm: h2\ngamma0: 2.0\ngamma_ub: 50.0\nmax_iterations: 3\n"
            "solver: clarabel\n"
        ),
    )
    assert (spec.norm, spec.gamma0, spec.max_iterations) == ("h2", 2.0, 3)
    kwargs = spec.reweighting_kwargs()
    design = design_sparse_actuators(
        two_oscillators_model, **kwargs, progress=None
    )
    assert design.norm == "h2" and design.gamma0 == 2.0
    assert spec.lmi_kwargs()["actuators"] is None
    with pytest.raises(ValueError, match="select_actuators"):
        DesignSpec(actuators=[0]).reweighting_kwargs()


@pytest.fixture
def two_oscillators_model():
    from conftest import two_oscillators

    return two_oscillators()
