"""drake_sparse.solvers.cvxopt_solver.ProgressWatch and the grouped Schur
complement of drake_sparse.solvers.kkt.sparse_lmi_kkt (vertex blocks summed
in compressed form)."""

import io

import numpy as np
import pytest
from kkt_programs import captured_kkt, hinf_program

from drake_sparse.solvers.cvxopt_solver import ProgressWatch, solve_with_cvxopt
from drake_sparse.solvers.kkt import sparse_lmi_kkt as cvxopt_kkt
from drake_sparse.solvers.kkt.compress import KronGroup

# CVXOPT's progress lines, iterations 19-24 of the 10-bar wing's H2
# program (control in z, gamma0 = 1.5; printed by CVXOPT 1.3 on main,
# 14 Dec 2026): the residuals reach 1e-7 and then grow (the endgame's
# accuracy is lost), and CVXOPT went on to its 100-iteration cap.
_LOG = """\
     pcost       dcost       gap    pres   dres   k/t
19:  1.2879e+01  1.2879e+01  3e-05  1e-10  1e-06  8e-08
20:  1.2879e+01  1.2879e+01  2e-06  1e-11  1e-07  8e-09
21:  1.2879e+01  1.2879e+01  7e-08  4e-13  2e-07  2e-10
22:  1.2879e+01  1.2879e+01  3e-09  8e-11  3e-07  9e-12
23:  1.2879e+01  1.2879e+01  3e-10  1e-08  9e-05  8e-13
24:  1.2879e+01  1.2879e+01  4e-11  5e-07  1e-03  1e-13
"""


def test_watch_stops_at_the_first_diverging_iterate():
    # The best max(pres, dres) is 1e-7 (iteration 20); 2e-7 and 3e-7 are
    # within the growth factor 5, 9e-5 is not.
    w = ProgressWatch()
    seen = []
    for line in _LOG.splitlines(keepends=True):
        w.write(line)
        seen.append(w.diverged())
    assert seen == [False, False, False, False, False, True, True]
    assert w.lines == 6 and w.best == pytest.approx(1e-7)


def test_watch_never_stops_a_converging_run_and_passes_other_text():
    # A run that is not yet near (relative gap 1e-2) may grow; other text
    # printed meanwhile reaches the passthrough stream, CVXOPT's own lines
    # the echo only.
    echo, other = io.StringIO(), io.StringIO()
    w = ProgressWatch(echo=echo, passthrough=other)
    w.write(" 0:  3.3788e+02  8.5475e+02  8e+03  3e-01  1e+04  1e+00\n")
    w.write(" 1:  1.7720e+02  2.7165e+02  1e+03  5e-02  2e+05  2e-01\n")
    w.write("user text\nOptimal solution found.\n")
    assert not w.diverged()
    assert other.getvalue() == "user text\n"
    assert echo.getvalue().count("\n") == 3


def test_diverged_stops_conelp_with_its_iterate():
    # The KKT solver's hook: stop at the 6th factorisation. CVXOPT returns
    # iterate 5 (status judged by its residuals), having run 5 iterations.
    import drake_sparse.solvers.cvxopt_solver as cd

    calls = []

    class Stop(ProgressWatch):
        def diverged(self):
            calls.append(self.lines)
            return len(calls) > 6

    orig = cd.ProgressWatch
    cd.ProgressWatch = Stop
    try:
        r = solve_with_cvxopt(hinf_program())
    finally:
        cd.ProgressWatch = orig
    assert r.iterations == 5
    assert r.status in ("AlmostSolved", "NumericalError")


def _wing_vertex_kkt(num_bars, iterations):
    from drake_sparse.lmi.formulations import build_lmi_problem
    from drake_sparse.wing.lpv import wing_lpv_model
    from drake_sparse.wing.plant import WingParams

    model = wing_lpv_model(WingParams(num_bars=num_bars), max_angle=0.5)
    p = build_lmi_problem(model, norm="hinf", gamma0=0.15, gamma_ub=196,
                          formulation="vertices")
    return captured_kkt(p.to_program()[0], iterations)


def test_grouped_schur_matches_block_by_block_on_wing_vertex_form():
    # The 3-bar wing's 8 vertex blocks form one KronGroup (a vertex with
    # rho_j = 0 lacks W_j's variables); H summed in compressed form equals
    # the sum of every block's expanded C^T T C (relative 1e-12 of H's
    # largest entry), at the scaling of iteration 12.
    kkt, W = _wing_vertex_kkt(3, 12)
    R = [np.array(r) for r in W["rti"]]
    kron = [g for g in kkt.groups if g[2] is not None]
    assert len(kron) == 1 and len(kron[0][0]) == 8
    n = kkt.n
    H_ref = np.zeros((n, n))
    H_grp = np.zeros((n, n))
    for blk, r in zip(kkt.blocks, R, strict=True):
        v = blk.vars
        H_ref[np.ix_(v, v)] += blk.schur(r)
    for members, idx, kr in kkt.groups:
        Hg = (kr.sum([kkt.blocks[k].base_schur(R[k]) for k in members])
              if kr is not None else kkt.blocks[members[0]].schur(
                  R[members[0]]))
        H_grp.ravel()[idx] += Hg.ravel()
    np.testing.assert_allclose(H_grp, H_ref, rtol=0,
                               atol=1e-12 * np.abs(H_ref).max())


def test_kron_group_refuses_many_classes():
    # Every base its own scale pattern: more classes than max_classes.
    base = np.array([0, 0, 1, 1, 2, 2])
    S = np.array([[1.0, 2.0, 1.0, 3.0, 1.0, 4.0]])
    with pytest.raises(ValueError, match="classes"):
        KronGroup(base, S, max_classes=2)
    g = KronGroup(base, S, max_classes=3)
    Q = [np.arange(9.0).reshape(3, 3) + np.arange(9.0).reshape(3, 3).T]
    ref = np.outer(S[0], S[0]) * Q[0][np.ix_(base, base)]
    np.testing.assert_allclose(g.sum(Q), ref, rtol=1e-15)


def test_kkt_block_count_unchanged_by_groups():
    # Every block is in exactly one group.
    kkt, _ = _wing_vertex_kkt(2, 1)
    members = sorted(k for g in kkt.groups for k in g[0])
    assert members == list(range(len(kkt.blocks)))
    assert isinstance(kkt, cvxopt_kkt.SparseLmiKkt)


def test_qr_max_entries_reaches_the_kkt_solver(monkeypatch):
    # The adapter's qr_max_entries bounds the own QR endgame too (before
    # 14 Dec only CVXOPT's kkt_qr factory saw it): with 1 the endgame is
    # off (1 entry), with the default it is on for the two-oscillator
    # program. (The adapter sets it at the reset before each run.)
    seen = []
    orig = cvxopt_kkt.SparseLmiKkt.reset

    def reset(self, **kw):
        orig(self, **kw)
        if kw.get("diverged") is not None:  # (not the constructor's)
            seen.append(self.own_qr)

    monkeypatch.setattr(cvxopt_kkt.SparseLmiKkt, "reset", reset)
    solve_with_cvxopt(hinf_program(), {"qr_max_entries": 1.0})
    solve_with_cvxopt(hinf_program())
    assert seen == [False, True]
