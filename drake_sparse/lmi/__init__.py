"""Layer 4, the LMIs: Theorems 1 and 2 of the paper in MathematicalProgram.

- ``synthesis``: :func:`~drake_sparse.lmi.synthesis.solve_sparse_lmi`,
  one weighted-l1 LMI design (Theorem 1, H-infinity; Theorem 2, H2);
- ``formulations``: choosing and building one program;
- ``vertex``: the LMIs at the ``2**p`` vertices of the box (exact);
- ``cuts``: the same LMIs at a working set of vertices, grown by a
  batched oracle over all vertices (exact, the vertex form's answer);
- ``multiplier``: the LMIs on the whole box by multipliers (polynomial
  in ``p``, sufficient);
- ``failures``: the theorems under actuator failures (passive with a
  common X or held Lyapunov matrices per scenario, or a bank);
- ``passive``: the passive problem's descent to a Lyapunov matrix per
  failure scenario (one controller);
- ``algebra``: affine matrix functions of the decision vector;
- ``solve``: posing, solving and checking one LMI program;
- ``solution``: the solution of one problem;
- ``gamma0``: the smallest achievable and the largest meaningful gamma0;
- ``arguments``: the entry points' argument checks.

May import: :mod:`drake_sparse.common`, :mod:`drake_sparse.model`,
:mod:`drake_sparse.solvers`.
"""
