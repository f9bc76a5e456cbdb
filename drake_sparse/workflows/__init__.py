"""Layer 10, workflows: many designs and their safe outputs.

- ``study``, ``study_tasks``, ``study_report``: the paper's study
  (designs, nonlinear simulations, figures, replays, summary);
- ``sweep``, ``sweep_config``, ``sweep_plots``: the trade-off curve over
  gamma0;
- ``output``: output paths checked before the work, never a user's file
  removed;

May import: every layer below, including the :mod:`drake_sparse.wing`
application (the study is the paper's wing study).
"""
