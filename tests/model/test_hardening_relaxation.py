"""Hardening round 2 (issue 15): the lead's follow-ups of the helpers' fixes.

Each test failed before its fix.
"""

import time

import numpy as np

from drake_sparse.model.lpv import AffineLpvModel
from drake_sparse.model.relaxation import is_relaxation


def _scalar_model(p):
    one = dict(Bu=np.ones((1, 1)), Bw=np.ones((1, 1)), Cz=np.ones((1, 1)),
               Du=np.zeros((1, 1)), Dw=np.zeros((1, 1)))
    lpv = AffineLpvModel(
        A=[-np.ones((1, 1))] + [0.01 * np.ones((1, 1))] * p,
        rho_lower=[0.0] * p, rho_upper=[0.5] * p, **one,
    )
    return AffineLpvModel(A=-np.ones((1, 1)), **one), lpv


def test_the_relaxation_check_lists_no_2_to_the_p_vertices():
    # 40 parameters: 2**40 vertices would need 8.8 TB; before, the exact
    # search (study, sweep) called model.vertices() here and ran out of
    # memory. The LTI model is the LPV model at the lower corner (rho = 0,
    # by construction above), which is still found.
    lti, lpv = _scalar_model(40)
    t0 = time.process_time()
    assert is_relaxation(lti, lpv)
    assert time.process_time() - t0 < 1.0
    # And a model that is no relaxation is still told apart.
    assert not is_relaxation(
        AffineLpvModel(A=np.zeros((1, 1)), Bu=np.ones((1, 1)),
                       Bw=np.ones((1, 1)), Cz=np.ones((1, 1)),
                       Du=np.zeros((1, 1)), Dw=np.zeros((1, 1))), lpv)
