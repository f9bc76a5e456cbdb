"""Tests of CertificationConfig: the config path of certify_design gives the
same certificate as the keyword path, loads from YAML, and refuses bad
values and conflicting shorthands with one-line errors."""

import dataclasses
import math

import numpy as np
import pytest
from conftest import two_oscillators
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

from drake_sparse import CertificationConfig, CertificationTolerances
from drake_sparse.certify.certify import DEFAULT_TOLERANCES, certify_design


@pytest.fixture(scope="module")
def model():
    return two_oscillators()


@pytest.fixture(scope="module", params=["hinf", "h2"])
def design(request, model):
    """A sparse design of two_oscillators (actuators 0, 1) from the LMIs."""
    from drake_sparse.lmi import synthesis

    norm = request.param
    sol = synthesis.solve_sparse_lmi(
        model, norm=norm, gamma0=2.0, gamma_ub=5.0, actuators=[0, 1]
    )
    return norm, dict(
        gamma0=2.0, X=sol.X, W=sol.W, gammas=sol.gammas, Z=sol.Z,
        actuators=sol.actuators, gamma_ub=5.0,
    )  # fmt: skip


def _assert_same_margins(a, b):
    """Margins equal to 1e-12 (numbers) or exactly (None, sizes)."""
    assert a.keys() == b.keys()
    for key in a:
        x, y = a[key], b[key]
        if isinstance(x, dict):
            assert x.keys() == y.keys(), key
            for k in x:
                np.testing.assert_allclose(x[k], y[k], rtol=0, atol=1e-12)
        elif isinstance(x, list) and any(v is None for v in x):
            assert [v is None for v in x] == [v is None for v in y], key
            for u, v in zip(x, y, strict=True):
                if u is not None:
                    np.testing.assert_allclose(u, v, rtol=0, atol=1e-12)
        elif x is None:
            assert y is None, key
        else:
            np.testing.assert_allclose(x, y, rtol=0, atol=1e-12)


def test_defaults_are_the_default_tolerances():
    config = CertificationConfig()
    assert (config.num_samples, config.seed) == (64, 0)
    assert dataclasses.asdict(config.tolerances) == DEFAULT_TOLERANCES
    config.validate()


def test_config_path_gives_the_keyword_path_certificate(model, design):
    norm, d = design
    tol = {"lmi_rtol": 2e-7, "norm_rtol": 3e-6}
    by_keyword = certify_design(
        model, norm=norm, **d, num_samples=12, seed=3, tolerances=tol
    )
    config = CertificationConfig(
        num_samples=12, seed=3,
        tolerances=CertificationTolerances(lmi_rtol=2e-7, norm_rtol=3e-6),
    )  # fmt: skip
    by_config = certify_design(model, norm=norm, **d, config=config)
    assert by_keyword.passed and by_config.passed, by_config.failures
    assert by_config.failures == by_keyword.failures
    assert by_config.tolerances == by_keyword.tolerances
    assert by_config.seed == by_keyword.seed == 3
    assert by_config.margins["num_samples"] == 12
    _assert_same_margins(by_config.margins, by_keyword.margins)
    assert [c["passed"] for c in by_config.checks] == [
        c["passed"] for c in by_keyword.checks
    ]
    # The defaults: no config is CertificationConfig().
    _assert_same_margins(
        certify_design(model, norm=norm, **d).margins,
        certify_design(
            model, norm=norm, **d, config=CertificationConfig()
        ).margins,
    )
    # A shorthand that agrees with the config is accepted.
    same = certify_design(
        model, norm=norm, **d, config=config, seed=3, num_samples=12,
        tolerances={"lmi_rtol": 2e-7},
    )  # fmt: skip
    _assert_same_margins(same.margins, by_config.margins)


def test_yaml_round_trip_and_load():
    config = CertificationConfig(
        num_samples=7, seed=11,
        tolerances=CertificationTolerances(hinf_rtol=1e-9,
                                           stability_rtol=1e-8),
    )  # fmt: skip
    text = yaml_dump_typed(config)
    assert yaml_load_typed(schema=CertificationConfig, data=text) == config
    loaded = yaml_load_typed(
        schema=CertificationConfig,
        data="num_samples: 5\ntolerances:\n  norm_rtol: 1.0e-5\n",
    )
    assert loaded == CertificationConfig(
        num_samples=5, tolerances=CertificationTolerances(norm_rtol=1e-5)
    )
    # Unknown fields are refused by the loader.
    with pytest.raises(RuntimeError, match="num_sample"):
        yaml_load_typed(schema=CertificationConfig, data="num_sample: 5")


@pytest.mark.parametrize(
    "config, match",
    [
        (CertificationConfig(seed=-1),
         r"^CertificationConfig\.seed must be an integer >= 0, got -1$"),
        (CertificationConfig(num_samples=-2),
         r"^CertificationConfig\.num_samples must be an integer >= 0"),
        (CertificationConfig(num_samples=2.5),
         r"^CertificationConfig\.num_samples must be an integer"),
        (CertificationConfig(
            tolerances=CertificationTolerances(lmi_rtol=math.nan)),
         r"^CertificationTolerances\.lmi_rtol must be finite and >= 0, "
         r"got nan$"),
        (CertificationConfig(
            tolerances=CertificationTolerances(norm_rtol=-1e-6)),
         r"^CertificationTolerances\.norm_rtol must be finite"),
        (CertificationConfig(
            tolerances=CertificationTolerances(hinf_rtol=0.0)),
         r"^CertificationTolerances\.hinf_rtol must be in \(0, 1\)"),
    ],
)  # fmt: skip
def test_bad_values_are_one_line_errors_naming_the_field(
    model, design, config, match
):
    with pytest.raises(ValueError, match=match) as err:
        config.validate()
    assert "\n" not in str(err.value)
    norm, d = design
    with pytest.raises(ValueError, match=match):
        certify_design(model, norm=norm, **d, config=config)


def test_bad_shorthands_name_the_field(model, design):
    norm, d = design
    with pytest.raises(ValueError, match=r"CertificationConfig\.seed"):
        certify_design(model, norm=norm, **d, seed=-1)
    with pytest.raises(
        ValueError, match=r"CertificationTolerances\.stability_rtol"
    ):
        certify_design(
            model, norm=norm, **d, tolerances={"stability_rtol": math.nan}
        )
    with pytest.raises(ValueError, match="unknown keys"):
        certify_design(model, norm=norm, **d, tolerances={"lmi_tol": 1e-7})


def test_config_and_conflicting_shorthand_refused(model, design):
    norm, d = design
    config = CertificationConfig(num_samples=12, seed=3)
    for kwargs, match in (
        (dict(seed=4), r"^seed=4 disagrees with config\.seed=3; pass one"),
        (dict(num_samples=64),
         r"^num_samples=64 disagrees with config\.num_samples=12"),
        (dict(tolerances={"lmi_rtol": 1e-6}),
         r"^tolerances\['lmi_rtol'\]=1e-06 disagrees with "
         r"config\.tolerances\.lmi_rtol=1e-07"),
    ):  # fmt: skip
        with pytest.raises(ValueError, match=match) as err:
            certify_design(model, norm=norm, **d, config=config, **kwargs)
        assert "\n" not in str(err.value)
    with pytest.raises(ValueError, match="config must be a Certification"):
        certify_design(model, norm=norm, **d, config={"seed": 3})
