"""The paper's flexible wing: one application of the drake_sparse core.

A chain of bars joined by nonlinear torsional springs, as a Drake
``MultibodyPlant`` from generated SDF (``plant``), its quasi-LPV and LTI
models derived from that plant (``lpv``), and the wing in the core's closed
loop (``closed_loop``: ports, box, markers, camera). The core
(``drake_sparse.lpv``, ``synthesis``, ``certify``, ``reweighting``,
``design``, ``controller``, ``closed_loop``, ``simulation``, ...) never
imports this package.
"""

from drake_sparse.wing.closed_loop import (
    WING_PORTS,
    build_wing_closed_loop,
    linearize_wing_closed_loop,
    wing_camera,
    wing_markers,
)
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
    "WING_PORTS",
    "MakeWingPlant",
    "OutputWeights",
    "WingForce",
    "WingForce_",
    "WingParams",
    "build_wing_closed_loop",
    "linearize_wing_closed_loop",
    "wing_camera",
    "wing_lpv_model",
    "wing_lti_model",
    "wing_markers",
    "wing_plant",
    "wing_scheduling",
    "wing_sdf",
]
