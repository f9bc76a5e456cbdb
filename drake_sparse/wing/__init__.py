"""Layer 9, the paper's flexible wing: an application of the drake_sparse
core.

A chain of bars joined by nonlinear torsional springs, as a Drake
``MultibodyPlant`` from generated SDF (``plant``), its quasi-LPV and LTI
models derived from that plant (``lpv``), and the wing in the core's closed
loop (``closed_loop``: ports, box, markers, camera). The core
(every layer from :mod:`drake_sparse.common` to
:mod:`drake_sparse.systems`) never imports this package; this package
may import every one of them, and :mod:`drake_sparse.workflows` and
:mod:`drake_sparse.cli` import it. Its public names are re-exported
here: ``drake_sparse.wing`` is the application's face.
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
