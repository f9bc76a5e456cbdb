"""drake_sparse: sparse actuation with H2/H-infinity gain-scheduled state
feedback for quasi-LPV systems, built on Drake.

The public API is this package's top level (``from drake_sparse import
...``, names in ``__all__``); the core, one module a stage:

- ``spec``: the vocabulary (norm names, actuator sets, ``DesignSpec``).
- ``lpv``: affine LPV models over a parameter box.
- ``synthesis``: Theorems 1 and 2 as LMIs in MathematicalProgram (the
  formulations in ``vertex_lmis`` and ``multiplier_lmis``; solving in
  ``lmi_solve``, through ``clarabel_direct`` or ``cvxopt_direct``, whose
  KKT solver ``cvxopt_kkt`` exploits the LMIs' sparsity).
- ``certify``: independent checks of a design (norms, eigenvalues, margins).
- ``reweighting``: iterative reweighted l1, pruning, baselines; ``polish``
  and ``subset_search`` (exact minimum sets), ``selection`` (all three).
- ``executor``: independent tasks serially, on a process pool or on Dask.
- ``design``: the design result and its JSON file.
- ``controller``: the gain-scheduled controller as a Drake System.
- ``from_drake``, ``point_forces``, ``interop``, ``model_file``: models
  from a Drake System, from python-control/scipy and from a file.
- ``disturbance``: the paper's disturbance and initial condition.
- ``plant_model``: a plant's ports and linearisation, the plant/model
  check.
- ``closed_loop``: any plant under the controller, as one Diagram.
- ``simulation``: running it; ``run_metrics``: summary numbers of a run;
  ``replay``: Meshcat replays with actuator markers.

Applications on top of the core (not imported by it):

- ``wing``: the paper's flexible wing (MultibodyPlant from generated SDF),
  its LPV and LTI models and its closed loop.
- ``study`` (with ``study_tasks``, ``study_report``): the paper's study,
  figures and Meshcat replays.
- ``sweep``: the trade-off curve over gamma0; ``cli``: the commands.

Names are imported on first use, so ``import drake_sparse`` stays cheap.

Examples
--------
>>> import drake_sparse
>>> drake_sparse.NORMS
('hinf', 'h2')
>>> from drake_sparse import AffineLpvModel, design_sparse_actuators
"""

import importlib
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

# Public name -> the module that defines it.
_EXPORTS = {
    # spec
    "NORMS": "spec",
    "DesignSpec": "spec",
    "validate_actuators": "spec",
    "validate_norm": "spec",
    # lpv
    "AffineLpvModel": "lpv",
    "LtiMatrices": "lpv",
    # synthesis
    "InfeasibleSpecificationError": "synthesis",
    "LmiSolution": "synthesis",
    "SolverFailureError": "synthesis",
    "SolverUnavailableError": "synthesis",
    "available_solvers": "synthesis",
    "minimum_gamma0": "synthesis",
    "minimum_gamma0_design": "synthesis",
    "solve_sparse_lmi": "synthesis",
    # solver adapters (MathematicalProgram -> pip Clarabel / CVXOPT)
    "solve_with_clarabel": "clarabel_direct",
    "solve_with_cvxopt": "cvxopt_direct",
    # certify
    "Certificate": "certify",
    "certify_design": "certify",
    "h2_norm": "certify",
    "hinf_norm": "certify",
    # reweighting
    "BaselineResult": "reweighting",
    "CertificationError": "reweighting",
    "compare_with_baselines": "reweighting",
    "design_sparse_actuators": "reweighting",
    "exhaustive_minimum_set": "reweighting",
    "greedy_elimination": "reweighting",
    "polish_design": "reweighting",
    # selection
    "Selection": "selection",
    "select_actuators": "selection",
    # executor
    "Executor": "executor",
    "make_executor": "executor",
    # design
    "DesignFileError": "design",
    "ModelMismatchError": "design",
    "SparseDesign": "design",
    # controller
    "GainScheduledController": "controller",
    # disturbance
    "DisturbanceConfig": "disturbance",
    "initial_condition": "disturbance",
    "make_disturbance": "disturbance",
    # closed_loop
    "ClosedLoop": "closed_loop",
    "build_closed_loop": "closed_loop",
    "linearize_closed_loop": "closed_loop",
    # plant_model
    "check_plant_model": "plant_model",
    "plant_linearization": "plant_model",
    # simulation
    "Trajectory": "simulation",
    "default_simulator_config": "simulation",
    "simulate": "simulation",
    # metrics
    "metrics": "run_metrics",
    # from_drake
    "Linearization": "from_drake",
    "linearize_ports": "from_drake",
    "lpv_from_drake_system": "from_drake",
    "lpv_from_samples": "from_drake",
    "lti_from_drake_system": "from_drake",
    # interop
    "closed_loop_statespace": "interop",
    "lti_from_statespace": "interop",
    "model_statespace": "interop",
    # model_file
    "ModelFileError": "model_file",
    "load_lpv_model": "model_file",
    "save_lpv_model": "model_file",
    # point_forces
    "PointForce": "point_forces",
    "PointForces": "point_forces",
    "add_point_forces": "point_forces",
    # replay
    "ActuatorMarker": "replay",
    "add_actuator_markers": "replay",
    "body_markers": "replay",
}

__all__ = [
    "ActuatorMarker",
    "AffineLpvModel",
    "BaselineResult",
    "Certificate",
    "CertificationError",
    "ClosedLoop",
    "DesignFileError",
    "DesignSpec",
    "DisturbanceConfig",
    "Executor",
    "GainScheduledController",
    "InfeasibleSpecificationError",
    "Linearization",
    "LmiSolution",
    "LtiMatrices",
    "ModelFileError",
    "ModelMismatchError",
    "NORMS",
    "PointForce",
    "PointForces",
    "Selection",
    "SolverFailureError",
    "SolverUnavailableError",
    "SparseDesign",
    "Trajectory",
    "add_actuator_markers",
    "add_point_forces",
    "available_solvers",
    "body_markers",
    "build_closed_loop",
    "certify_design",
    "check_plant_model",
    "closed_loop_statespace",
    "compare_with_baselines",
    "default_simulator_config",
    "design_sparse_actuators",
    "exhaustive_minimum_set",
    "greedy_elimination",
    "h2_norm",
    "hinf_norm",
    "initial_condition",
    "linearize_closed_loop",
    "linearize_ports",
    "load_lpv_model",
    "lpv_from_drake_system",
    "lpv_from_samples",
    "lti_from_drake_system",
    "lti_from_statespace",
    "make_disturbance",
    "make_executor",
    "metrics",
    "minimum_gamma0",
    "minimum_gamma0_design",
    "model_statespace",
    "plant_linearization",
    "polish_design",
    "save_lpv_model",
    "select_actuators",
    "simulate",
    "solve_sparse_lmi",
    "solve_with_clarabel",
    "solve_with_cvxopt",
    "validate_actuators",
    "validate_norm",
    "__version__",
]

if TYPE_CHECKING:
    from drake_sparse.certify import (
        Certificate,
        certify_design,
        h2_norm,
        hinf_norm,
    )
    from drake_sparse.clarabel_direct import solve_with_clarabel
    from drake_sparse.closed_loop import (
        ClosedLoop,
        build_closed_loop,
        linearize_closed_loop,
    )
    from drake_sparse.controller import GainScheduledController
    from drake_sparse.cvxopt_direct import solve_with_cvxopt
    from drake_sparse.design import (
        DesignFileError,
        ModelMismatchError,
        SparseDesign,
    )
    from drake_sparse.disturbance import (
        DisturbanceConfig,
        initial_condition,
        make_disturbance,
    )
    from drake_sparse.executor import Executor, make_executor
    from drake_sparse.from_drake import (
        Linearization,
        linearize_ports,
        lpv_from_drake_system,
        lpv_from_samples,
        lti_from_drake_system,
    )
    from drake_sparse.interop import (
        closed_loop_statespace,
        lti_from_statespace,
        model_statespace,
    )
    from drake_sparse.lpv import AffineLpvModel, LtiMatrices
    from drake_sparse.model_file import (
        ModelFileError,
        load_lpv_model,
        save_lpv_model,
    )
    from drake_sparse.plant_model import (
        check_plant_model,
        plant_linearization,
    )
    from drake_sparse.point_forces import (
        PointForce,
        PointForces,
        add_point_forces,
    )
    from drake_sparse.replay import (
        ActuatorMarker,
        add_actuator_markers,
        body_markers,
    )
    from drake_sparse.reweighting import (
        BaselineResult,
        CertificationError,
        compare_with_baselines,
        design_sparse_actuators,
        exhaustive_minimum_set,
        greedy_elimination,
        polish_design,
    )
    from drake_sparse.run_metrics import metrics
    from drake_sparse.selection import Selection, select_actuators
    from drake_sparse.simulation import (
        Trajectory,
        default_simulator_config,
        simulate,
    )
    from drake_sparse.spec import (
        NORMS,
        DesignSpec,
        validate_actuators,
        validate_norm,
    )
    from drake_sparse.synthesis import (
        InfeasibleSpecificationError,
        LmiSolution,
        SolverFailureError,
        SolverUnavailableError,
        available_solvers,
        minimum_gamma0,
        minimum_gamma0_design,
        solve_sparse_lmi,
    )


def __getattr__(name: str) -> Any:
    # PEP 562: import the defining module on first use of a public name.
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'drake_sparse' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"drake_sparse.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
