"""Layer 3, solvers: a MathematicalProgram's conic data to a solution.

- ``conic_program``: the program read into solver-neutral conic data;
- ``contract``: what every solver backend implements (``SdpSolver``) and
  answers (``SolverResult``, its ``Outcome``);
- ``registry``: the backends by name, their options, ``"auto"``;
- ``clarabel_solver``: the pip Clarabel (faer) on that data, and its
  backend;
- ``cvxopt_solver``: CVXOPT's ``conelp`` with the project's KKT solver,
  and its backend;
- ``drake_solvers``: Drake's bundled solvers (Clarabel, MOSEK, SCS, CSDP)
  as backends;
- ``kkt``: that KKT solver, which exploits the LMIs' sparsity.

May import: :mod:`drake_sparse.common`.
"""
