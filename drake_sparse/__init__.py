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
    "NORMS": "common.spec",
    "DesignSpec": "common.spec",
    "validate_actuators": "common.spec",
    "validate_norm": "common.spec",
    # lpv
    "AffineLpvModel": "model.lpv",
    "LtiMatrices": "model.lpv",
    # synthesis
    "InfeasibleSpecificationError": "common.errors",
    "LmiSolution": "lmi.solution",
    "SolverFailureError": "common.errors",
    "SolverUnavailableError": "common.errors",
    "available_solvers": "solvers.registry",
    "minimum_gamma0": "lmi.gamma0",
    "minimum_gamma0_design": "lmi.gamma0",
    "solve_sparse_lmi": "lmi.synthesis",
    # solver adapters (MathematicalProgram -> pip Clarabel / CVXOPT)
    "solve_with_clarabel": "solvers.clarabel_solver",
    "solve_with_cvxopt": "solvers.cvxopt_solver",
    # certify
    "Certificate": "certify.certificate",
    "certify_design": "certify.certify",
    "h2_norm": "certify.norms",
    "hinf_norm": "certify.norms",
    # reweighting
    "BaselineResult": "sparsity.baselines",
    "CertificationError": "sparsity.polish",
    "compare_with_baselines": "sparsity.baselines",
    "design_sparse_actuators": "sparsity.reweighting",
    "exhaustive_minimum_set": "sparsity.baselines",
    "greedy_elimination": "sparsity.baselines",
    "polish_design": "sparsity.polish",
    # selection
    "Selection": "sparsity.selection",
    "select_actuators": "sparsity.selection",
    # executor
    "Executor": "common.executor",
    "make_executor": "common.executor",
    # design
    "DesignFileError": "design.checks",
    "ModelMismatchError": "design.checks",
    "SparseDesign": "design.sparse_design",
    # controller
    "GainScheduledController": "systems.controller",
    # disturbance
    "DisturbanceConfig": "systems.disturbance",
    "initial_condition": "systems.disturbance",
    "make_disturbance": "systems.disturbance",
    # closed_loop
    "ClosedLoop": "systems.closed_loop",
    "build_closed_loop": "systems.closed_loop",
    "linearize_closed_loop": "systems.closed_loop",
    # plant_model
    "check_plant_model": "systems.plant_model",
    "plant_linearization": "systems.plant_model",
    # simulation
    "Trajectory": "systems.simulation",
    "default_simulator_config": "systems.simulation",
    "simulate": "systems.simulation",
    # metrics
    "metrics": "systems.run_metrics",
    # from_drake
    "Linearization": "systems.from_drake",
    "linearize_ports": "systems.from_drake",
    "lpv_from_drake_system": "systems.from_drake",
    "lpv_from_samples": "model.fit",
    "lti_from_drake_system": "systems.from_drake",
    # interop
    "closed_loop_statespace": "model.interop",
    "lti_from_statespace": "model.interop",
    "model_statespace": "model.interop",
    # model_file
    "ModelFileError": "model.model_file",
    "load_lpv_model": "model.model_file",
    "save_lpv_model": "model.model_file",
    # point_forces
    "PointForce": "systems.point_forces",
    "PointForces": "systems.point_forces",
    "add_point_forces": "systems.point_forces",
    # replay
    "ActuatorMarker": "systems.replay",
    "add_actuator_markers": "systems.replay",
    "body_markers": "systems.replay",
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
    from drake_sparse.certify.certificate import Certificate
    from drake_sparse.certify.certify import certify_design
    from drake_sparse.certify.norms import h2_norm, hinf_norm
    from drake_sparse.common.errors import (
        InfeasibleSpecificationError,
        SolverFailureError,
        SolverUnavailableError,
    )
    from drake_sparse.common.executor import Executor, make_executor
    from drake_sparse.common.spec import (
        NORMS,
        DesignSpec,
        validate_actuators,
        validate_norm,
    )
    from drake_sparse.design.checks import DesignFileError, ModelMismatchError
    from drake_sparse.design.sparse_design import SparseDesign
    from drake_sparse.lmi.gamma0 import minimum_gamma0, minimum_gamma0_design
    from drake_sparse.lmi.solution import LmiSolution
    from drake_sparse.lmi.synthesis import solve_sparse_lmi
    from drake_sparse.model.fit import lpv_from_samples
    from drake_sparse.model.interop import (
        closed_loop_statespace,
        lti_from_statespace,
        model_statespace,
    )
    from drake_sparse.model.lpv import AffineLpvModel, LtiMatrices
    from drake_sparse.model.model_file import (
        ModelFileError,
        load_lpv_model,
        save_lpv_model,
    )
    from drake_sparse.solvers.clarabel_solver import solve_with_clarabel
    from drake_sparse.solvers.cvxopt_solver import solve_with_cvxopt
    from drake_sparse.solvers.registry import available_solvers
    from drake_sparse.sparsity.baselines import (
        BaselineResult,
        compare_with_baselines,
        exhaustive_minimum_set,
        greedy_elimination,
    )
    from drake_sparse.sparsity.polish import CertificationError, polish_design
    from drake_sparse.sparsity.reweighting import design_sparse_actuators
    from drake_sparse.sparsity.selection import Selection, select_actuators
    from drake_sparse.systems.closed_loop import (
        ClosedLoop,
        build_closed_loop,
        linearize_closed_loop,
    )
    from drake_sparse.systems.controller import GainScheduledController
    from drake_sparse.systems.disturbance import (
        DisturbanceConfig,
        initial_condition,
        make_disturbance,
    )
    from drake_sparse.systems.from_drake import (
        Linearization,
        linearize_ports,
        lpv_from_drake_system,
        lti_from_drake_system,
    )
    from drake_sparse.systems.plant_model import (
        check_plant_model,
        plant_linearization,
    )
    from drake_sparse.systems.point_forces import (
        PointForce,
        PointForces,
        add_point_forces,
    )
    from drake_sparse.systems.replay import (
        ActuatorMarker,
        add_actuator_markers,
        body_markers,
    )
    from drake_sparse.systems.run_metrics import metrics
    from drake_sparse.systems.simulation import (
        Trajectory,
        default_simulator_config,
        simulate,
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
