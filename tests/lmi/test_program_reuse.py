"""One program, many solves (issue 18, item 5): the reweighting's solves
differ only in their weights, so they share one built program
(:class:`drake_sparse.lmi.solve.ProgramCache`).

Reference values are fresh builds of the same problem: a kept program
solved with new weights must give the fresh build's answer. The solver
sees the same data and runs the same iterations, so the tolerance is
rounding (relative 1e-9).
"""

import numpy as np
import pytest

from drake_sparse.lmi.formulations import make_builder
from drake_sparse.lmi.solve import ProgramCache, Reductions
from drake_sparse.lmi.synthesis import solve_sparse_lmi
from drake_sparse.solvers.conic_program import read_program
from drake_sparse.wing.lpv import wing_lpv_model
from drake_sparse.wing.plant import WingParams

# The 2-bar LPV wing (2 parameters, 4 vertices): small, but with every
# block the 5-bar wing's program has.
GAMMA0, GAMMA_UB = 0.3, 196.0


@pytest.fixture(scope="module")
def model():
    return wing_lpv_model(WingParams(num_bars=2))


def _problem(model, formulation, alpha, norm="hinf"):
    build = make_builder(
        model, formulation=formulation, factors=None, norm=norm,
        gamma0=GAMMA0, gamma_ub=GAMMA_UB, alpha=np.asarray(alpha),
        selected=[0, 1], pw=model.num_params, minimise_gamma0=False,
        reductions=Reductions())
    return build, build(1.0, 1e-7)


@pytest.mark.parametrize("formulation,norm", [
    ("vertices", "hinf"), ("vertices", "h2"), ("multiplier", "hinf")])
def test_weights_change_only_the_cost(model, formulation, norm):
    # The claim the reuse rests on: two weightings build the same LMIs,
    # margins and linear rows, and their conic programs differ in c only.
    b1, p1 = _problem(model, formulation, [1.0, 1.0], norm)
    b2, p2 = _problem(model, formulation, [0.25, 2.0], norm)
    assert b1.reuse is not None and b1.reuse.key == b2.reuse.key
    assert len(p1.lmis) == len(p2.lmis)
    for a, b in zip(p1.lmis, p2.lmis, strict=True):
        assert a.name == b.name and a.delta == b.delta
        np.testing.assert_array_equal(a.M.const, b.M.const)
        np.testing.assert_array_equal(a.M.coef, b.M.coef)
    assert [(n, d) for n, _, _, d in p1.linear] == [
        (n, d) for n, _, _, d in p2.linear]
    assert not np.array_equal(p1.cost, p2.cost)
    # The builder's own cost for a problem of the same key is the one
    # its build gives.
    np.testing.assert_array_equal(b2.reuse.cost(p1), p2.cost)
    d1 = read_program(p1.to_program()[0])
    d2 = read_program(p2.to_program()[0])
    for M1, M2 in [(d1.G_l, d2.G_l), (d1.A_eq, d2.A_eq)] + [
            (x.C, y.C) for x, y in zip(d1.blocks, d2.blocks, strict=True)]:
        assert (M1 != M2).nnz == 0
    np.testing.assert_array_equal(d1.h_l, d2.h_l)
    assert not np.array_equal(d1.q, d2.q)


def test_kept_program_gives_the_fresh_build_answer(model):
    # Three solves through one cache (the second and third with new
    # weights on the kept program) against fresh builds.
    cache = ProgramCache()
    kw = dict(norm="hinf", gamma0=GAMMA0, gamma_ub=GAMMA_UB)
    for weights in ([1.0, 1.0], [0.5, 3.0], [4.0, 0.2]):
        kept = solve_sparse_lmi(model, weights=weights, programs=cache, **kw)
        fresh = solve_sparse_lmi(model, weights=weights, **kw)
        assert kept.status == fresh.status == "Solved"
        assert kept.iterations == fresh.iterations
        np.testing.assert_allclose(kept.gammas, fresh.gammas, rtol=1e-9,
                                   atol=1e-12)
        np.testing.assert_allclose(kept.objective, fresh.objective,
                                   rtol=1e-9)
    assert (cache.misses, cache.hits, len(cache)) == (1, 2, 1)
    # Another actuator set is another program (the old one dropped; its
    # smallest gamma0 is 0.753, so gamma0 = 1).
    solve_sparse_lmi(model, actuators=[1], programs=cache,
                     **dict(kw, gamma0=1.0))
    assert (cache.misses, len(cache)) == (2, 1)


def test_program_cache_size_is_checked():
    with pytest.raises(ValueError, match="size"):
        ProgramCache(0)
