"""The vertex generation of the parameter-dependent conditions
(drake_sparse.lmi.pdlf: PdlfCutsBuilder, solve_pdlf_cuts) and the rate
bounds of the one spec and the configs (DesignSpec.rate_bounds, the study
and sweep configs' ``rate_bounds``).

Reference values: the parameter-dependent vertex form (every LMI at every
``(rho, d rho/dt)`` vertex, build_pdlf_problem without a working set) for
the vertex generation, whose optimum is that program's; the constant-X
vertex form (lmi.vertex) for the large-rate limit.
"""

import math

import numpy as np
import pytest

from drake_sparse.certify.certify import certify_design
from drake_sparse.common.errors import InvalidArgumentError
from drake_sparse.common.spec import DesignSpec
from drake_sparse.lmi.gamma0 import minimum_gamma0
from drake_sparse.lmi.pdlf import pdlf_pairs, shared_pdlf_working_set
from drake_sparse.lmi.synthesis import solve_sparse_lmi
from drake_sparse.model.lpv import AffineLpvModel
from drake_sparse.wing.lpv import wing_lpv_model, wing_parameter_names
from drake_sparse.workflows.study_config import load_study_config
from drake_sparse.workflows.sweep_config import SweepConfig


def _plant(rate=None):
    # An actuated oscillator whose stiffness (1 + rho_0, rho_0 in [0, 9])
    # and damping (0.2 + 0.3 rho_1, rho_1 in [0, 1]) vary: with both rates
    # bounded, 2**2 rho vertices times 2**2 rate vertices, 16 (rho,
    # d rho/dt) vertices per LMI family.
    A0 = np.array([[0.0, 1.0], [-1.0, -0.2]])
    A1 = np.array([[0.0, 0.0], [-1.0, 0.0]])
    A2 = np.array([[0.0, 0.0], [0.0, -0.3]])
    return AffineLpvModel(
        A=[A0, A1, A2], Bu=[[0.0], [0.3]], Bw=[[0.0], [1.0]],
        Cz=[[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]], Du=[[0.0], [0.0], [1.0]],
        Dw=np.zeros((3, 1)), rho_lower=[0.0, 0.0], rho_upper=[9.0, 1.0],
        parameter_names=["stiffness", "damping"], rate_bounds=rate)


def test_vertex_generation_equals_the_vertex_form():
    m = _plant([0.3, 0.3])
    assert pdlf_pairs(m) == 16
    g_vert = minimum_gamma0(m, norm="hinf", gamma_ub=100.0,
                            formulation="vertices")
    g_cuts = minimum_gamma0(m, norm="hinf", gamma_ub=100.0,
                            formulation="cuts")
    # Same program at the optimum: within 1e-4 relative (measured 4e-8,
    # 3.7428 against the constant X's 4.3944).
    assert g_cuts == pytest.approx(g_vert, rel=1e-4)
    assert g_cuts < 0.9 * minimum_gamma0(_plant(), norm="hinf",
                                         gamma_ub=100.0)
    ws = shared_pdlf_working_set(m, "hinf", 2)
    # The working set stopped short of all 16 vertices of a family, so
    # the oracle, not a full program, decided.
    assert ws.scans >= 1
    assert min(len(ws.of("performance")), len(ws.of("gramian"))) < 16
    # A design from it passes the independent certificate (all vertices of
    # the (rho, d rho/dt) box, the multi-convexity conditions).
    sol = solve_sparse_lmi(m, norm="hinf", gamma0=1.5 * g_cuts,
                           gamma_ub=100.0, formulation="cuts")
    assert sol.X_coeffs is not None
    cert = certify_design(
        m, norm="hinf", gamma0=1.5 * g_cuts, X=sol.X, W=sol.W,
        gammas=sol.gammas, actuators=sol.actuators, X_coeffs=sol.X_coeffs,
        rate_bounds=sol.rate_bounds, pdlf=sol.pdlf, num_samples=4)
    assert cert.passed, cert.failures


def test_vertex_generation_with_fast_rates_gives_the_constant_X_answer():
    # nu = 1e8 forces X_j to about 0 (docs/lpv.md): the constant-X
    # vertex form's minimum gamma0 within 1e-4 relative (measured 4e-6).
    g_const = minimum_gamma0(_plant(), norm="hinf", gamma_ub=100.0)
    g_fast = minimum_gamma0(_plant([1e8, 1e8]), norm="hinf",
                            gamma_ub=100.0, formulation="cuts")
    assert g_fast == pytest.approx(g_const, rel=1e-4)


def test_spec_rate_bounds_round_trip_through_a_config(tmp_path):
    names = wing_parameter_names(5)
    path = tmp_path / "study.yaml"
    path.write_text(f'rate_bounds:\n  "{names[1]}": 2.5\n'
                    f'  "{names[3]}": .inf\n')
    config = load_study_config(path)
    assert config.rate_bounds == {names[1]: 2.5, names[3]: math.inf}
    spec = DesignSpec(rate_bounds=config.rate_bounds)
    spec.validate()
    m = spec.model_with_rate_bounds(wing_lpv_model(max_angle=0.5))
    np.testing.assert_array_equal(
        m.rate_bounds, [np.inf, 2.5, np.inf, np.inf, np.inf])
    # The shipped scenario, written before the field, loads with none:
    # the model is returned unchanged (one constant X).
    old = load_study_config("models/study.yaml")
    assert old.rate_bounds == {}
    base = wing_lpv_model(max_angle=0.5)
    assert DesignSpec(rate_bounds=old.rate_bounds or None)\
        .model_with_rate_bounds(base) is base


@pytest.mark.parametrize("value, match", [
    (-1.0, r"DesignSpec.rate_bounds\['rho_0 = q_0\^2'\] must be a number"),
    (float("nan"), r"DesignSpec.rate_bounds\['rho_0 = q_0\^2'\] must be"),
    ("fast", r"DesignSpec.rate_bounds\['rho_0 = q_0\^2'\] must be"),
])
def test_bad_rate_bounds_are_one_line_errors(value, match):
    bad = {"rho_0 = q_0^2": value}
    for make in (lambda: DesignSpec(rate_bounds=bad).validate(),
                 lambda: DesignSpec(rate_bounds=bad).model_with_rate_bounds(
                     wing_lpv_model())):
        with pytest.raises(InvalidArgumentError, match=match) as e:
            make()
        assert "\n" not in str(e.value)
    with pytest.raises(InvalidArgumentError,
                       match=r"^rate_bounds\['rho_0 = q_0\^2'\] must"):
        SweepConfig(rate_bounds=bad).validate()


def test_unknown_parameter_names_are_one_line_errors(tmp_path):
    with pytest.raises(InvalidArgumentError,
                       match=r"DesignSpec.rate_bounds: 'airspeed' is not a "
                       r"parameter of the model \(parameters: \['rho_0"):
        DesignSpec(rate_bounds={"airspeed": 1.0}).model_with_rate_bounds(
            wing_lpv_model())
    path = tmp_path / "study.yaml"
    path.write_text('rate_bounds:\n  "rho_7 = q_7^2": 1.0\n')
    with pytest.raises(InvalidArgumentError,
                       match=r"^rate_bounds: 'rho_7 = q_7\^2' is not a "
                       "parameter of the wing's LPV model"):
        load_study_config(path)
    with pytest.raises(InvalidArgumentError, match=r"^rate_bounds: 'x'"):
        SweepConfig(models=["lpv"], rate_bounds={"x": 1.0}).validate()
