"""drake_sparse: sparse actuation with H2/H-infinity gain-scheduled state
feedback for quasi-LPV systems, built on Drake.

The pipeline, one module a stage:

- ``lpv``: affine LPV models over a parameter box.
- ``synthesis``: Theorems 1 and 2 as LMIs in MathematicalProgram.
- ``certify``: independent checks of a design (norms, eigenvalues, margins).
- ``reweighting``: iterative reweighted l1, pruning, baselines.
- ``design``: the design result and its JSON file.
- ``controller``: the gain-scheduled controller as a Drake System.
- ``closed_loop``: disturbance, closed-loop Diagram, simulation, metrics.

Applications on top of the core:

- ``wing``: the paper's flexible wing (MultibodyPlant from generated SDF)
  and its LPV and LTI models derived from the plant.
- ``study``: the paper's study, figures and Meshcat replays.
"""

__version__ = "0.1.0"
