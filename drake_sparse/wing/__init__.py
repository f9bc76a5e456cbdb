"""The paper's flexible wing: one application of the drake_sparse core.

A chain of bars joined by nonlinear torsional springs, as a Drake
``MultibodyPlant`` from generated SDF (``plant``), and its quasi-LPV and LTI
models derived from that plant (``lpv``). The core (``drake_sparse.lpv``,
``synthesis``, ``certify``, ``reweighting``, ``design``, ``controller``,
``closed_loop``) never imports this package.
"""

from drake_sparse.wing.lpv import (
    OutputWeights,
    wing_lpv_model,
    wing_lti_model,
    wing_scheduling,
)
from drake_sparse.wing.plant import (
    MakeWingPlant,
    WingForce,
    WingForce_,
    WingParams,
    wing_plant,
    wing_sdf,
)

__all__ = [
    "MakeWingPlant",
    "OutputWeights",
    "WingForce",
    "WingForce_",
    "WingParams",
    "wing_lpv_model",
    "wing_lti_model",
    "wing_plant",
    "wing_scheduling",
    "wing_sdf",
]
