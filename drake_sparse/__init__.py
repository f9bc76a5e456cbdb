"""drake_sparse: sparse actuation with H2/H-infinity gain-scheduled state
feedback for quasi-LPV systems, built on Drake.

The pipeline, one module a stage:

- ``wing``: the flexible-wing plant (MultibodyPlant from generated SDF).
- ``lpv``: affine LPV models over a parameter box; ``wing_lpv`` derives the
  wing's model from the Drake plant.
- ``synthesis``: Theorems 1 and 2 as LMIs in MathematicalProgram.
- ``certify``: independent checks of a design (norms, eigenvalues, margins).
- ``reweighting``: iterative reweighted l1, pruning, baselines.
- ``design``: the design result and its JSON file.
- ``controller``: the gain-scheduled controller as a Drake System.
- ``closed_loop``: disturbance, closed-loop Diagram, simulation, metrics.
- ``study``: the paper's study, figures and Meshcat replays.
"""

__version__ = "0.1.0"
