"""The exact minimum actuator set against a brute force over all subsets.

Reference: every subset solved with
:func:`drake_sparse.lmi.synthesis.solve_sparse_lmi` at the given ``gamma0``
(feasible when it returns a solution), computed in the test; the search
under test decides feasibility from minimum-gamma0 solves and skips sets
by monotonicity.
"""

import itertools

import pytest
from conftest import two_oscillators

from drake_sparse.common.errors import InfeasibleSpecificationError
from drake_sparse.common.executor import make_executor
from drake_sparse.lmi.synthesis import solve_sparse_lmi
from drake_sparse.sparsity.baselines import exhaustive_minimum_set
from drake_sparse.sparsity.subset_search import search_subsets
from drake_sparse.wing.lpv import wing_lti_model
from drake_sparse.wing.plant import WingParams


def brute_force(model, *, norm, gamma0, gamma_ub):
    """All minimum-cardinality sets feasible at gamma0 (sorted)."""
    for k in range(model.nu + 1):
        found = []
        for s in itertools.combinations(range(model.nu), k):
            try:
                solve_sparse_lmi(model, norm=norm, gamma0=gamma0,
                                 gamma_ub=gamma_ub, actuators=list(s))
            except InfeasibleSpecificationError:
                continue
            found.append(list(s))
        if found:
            return found
    return []


@pytest.fixture(scope="module")
def wing3():
    return wing_lti_model(WingParams(num_bars=3))


# gamma0 values between the minimum gamma0 of the full set and of the
# pairs (wing, 3 bars, gamma_UB = 196: full set 0.070 H-inf / 0.067 H2,
# best pair 0.140 / 0.240), so that the answers differ.
CASES = [
    ("oscillators", "hinf", 2.0, 1.5),
    ("oscillators", "h2", 2.0, 1.5),
    ("wing3", "hinf", 0.15, 196.0),
    ("wing3", "hinf", 0.10, 196.0),
    ("wing3", "h2", 0.30, 196.0),
    ("wing3", "h2", 0.10, 196.0),
]


@pytest.mark.parametrize("which, norm, gamma0, gamma_ub", CASES)
def test_exact_minimum_equals_brute_force(which, norm, gamma0, gamma_ub,
                                          wing3):
    model = two_oscillators() if which == "oscillators" else wing3
    expected = brute_force(model, norm=norm, gamma0=gamma0,
                           gamma_ub=gamma_ub)
    res = exhaustive_minimum_set(model, norm=norm, gamma0=gamma0,
                                 gamma_ub=gamma_ub)
    assert res.conclusive and res.solver_failures == []
    assert sorted(res.minimum_sets) == expected
    assert res.cardinality == len(expected[0])
    # Pruning: every set is solved or decided without a solve, and some
    # are skipped.
    assert res.num_solves + res.num_skipped == 2**model.nu
    assert res.num_skipped > 0


def test_one_search_answers_every_gamma0_up_to_its_threshold(wing3):
    table = search_subsets(wing3, norm="hinf", gamma_ub=196.0,
                           threshold=0.3)
    for gamma0 in (0.08, 0.15, 0.25, 0.3):
        expected = brute_force(wing3, norm="hinf", gamma0=gamma0,
                               gamma_ub=196.0)
        got = table.minimum(gamma0)
        assert sorted(got.sets) == expected, gamma0
        # The first set has the most margin: the smallest minimum gamma0.
        assert got.min_gamma0 == sorted(got.min_gamma0)
    with pytest.raises(ValueError, match="above the search threshold"):
        table.minimum(0.31)


def test_known_feasible_sets_save_solves(wing3):
    plain = search_subsets(wing3, norm="hinf", gamma_ub=196.0,
                           threshold=0.15)
    hinted = search_subsets(wing3, norm="hinf", gamma_ub=196.0,
                            threshold=0.15, known_feasible=[([0, 2], 0.15)])
    # The full set and {0, 2} need no solve: supersets of a feasible set.
    assert hinted.num_solves == plain.num_solves - 2
    assert hinted.minimum(0.15).sets == plain.minimum(0.15).sets == [[0, 2]]


def test_parallel_search_matches_serial(wing3):
    serial = search_subsets(wing3, norm="h2", gamma_ub=196.0, threshold=0.3)
    with make_executor(workers=2) as ex:
        par = search_subsets(wing3, norm="h2", gamma_ub=196.0,
                             threshold=0.3, executor=ex)
    assert par.values.keys() == serial.values.keys()
    for s, v in serial.values.items():
        # Same problem, same solver: equal up to the solver's accuracy.
        assert par.values[s] == pytest.approx(v, rel=1e-6), s


# The relaxation: the 3-bar LTI wing is the 3-bar LPV wing frozen at
# rho = 0 (a vertex of its box; checked by is_relaxation on the matrices).
@pytest.fixture(scope="module")
def lpv3_tables():
    from drake_sparse.wing.lpv import wing_lpv_model

    lti = wing_lti_model(WingParams(num_bars=3))
    lpv = wing_lpv_model(WingParams(num_bars=3), max_angle=0.5)
    spec = dict(norm="hinf", gamma_ub=196.0, threshold=0.15)
    lti_table = search_subsets(lti, **spec)
    plain = search_subsets(lpv, **spec)
    relaxed = search_subsets(lpv, relaxation=(lti, lti_table), **spec)
    return lti, lpv, lti_table, plain, relaxed


def test_the_lti_wing_is_a_relaxation_of_the_lpv_wing(lpv3_tables):
    from drake_sparse.model.lpv import AffineLpvModel
    from drake_sparse.model.relaxation import is_relaxation

    lti, lpv, lti_table, plain, _ = lpv3_tables
    assert is_relaxation(lti, lpv)
    assert not is_relaxation(lpv, lpv)  # not frozen
    m = lti.evaluate()
    moved = AffineLpvModel(A=m.A + 1e-6, Bu=m.Bu, Bw=m.Bw, Cz=m.Cz,
                           Du=m.Du, Dw=m.Dw)
    assert not is_relaxation(moved, lpv)
    # The premise, on the solves both searches made: g_LTI(S) <= g_LPV(S)
    # (to the solver's accuracy, 1e-4 relative).
    both = set(lti_table.values) & set(plain.values)
    assert both
    for s in both:
        g_lti, g_lpv = lti_table.values[s], plain.values[s]
        assert g_lti <= g_lpv * (1 + 1e-4) or g_lpv == float("inf"), s


def test_a_relaxation_skips_solves_and_keeps_the_minimum(lpv3_tables):
    _, _, _, plain, relaxed = lpv3_tables
    # Reference: the search without the relaxation (checked against the
    # brute force above).
    a, b = plain.minimum(0.15), relaxed.minimum(0.15)
    assert (b.cardinality, b.sets, b.conclusive) == (
        a.cardinality, a.sets, a.conclusive)
    assert relaxed.num_solves < plain.num_solves
    # Every set the relaxation decided without a solve has the same status
    # as in the plain search.
    for k in range(4):
        for s in itertools.combinations(range(3), k):
            assert relaxed.status(s, 0.15) == plain.status(s, 0.15), s


def test_a_table_round_trips_and_a_wrong_relaxation_is_refused(lpv3_tables):
    from drake_sparse.sparsity.subset_search import SubsetTable

    lti, lpv, lti_table, _, relaxed = lpv3_tables
    back = SubsetTable.from_dict(relaxed.to_dict())
    assert back.values == relaxed.values
    assert back.relaxed.values == lti_table.values
    from drake_sparse.sparsity.subset_search import default_solver

    assert back.spec == relaxed.spec == dict(
        norm="hinf", gamma_ub=196.0, scheduled=True, solver=default_solver())
    assert back.minimum(0.15) == relaxed.minimum(0.15)
    spec = dict(gamma_ub=196.0, threshold=0.15)
    with pytest.raises(ValueError, match="relaxation: .*norm is 'hinf'"):
        search_subsets(lpv, norm="h2", relaxation=(lti, lti_table), **spec)
    with pytest.raises(ValueError, match="gamma_ub 196 is below 400"):
        search_subsets(lpv, norm="hinf", gamma_ub=400.0, threshold=0.15,
                       relaxation=(lti, lti_table))
    with pytest.raises(ValueError, match="not this model frozen"):
        search_subsets(lpv, norm="hinf", relaxation=(lpv, lti_table),
                       **spec)
