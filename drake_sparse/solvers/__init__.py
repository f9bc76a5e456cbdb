"""Layer 3, solvers: a MathematicalProgram's conic data to a solution.

- ``conic_program``: the program read into solver-neutral conic data;
- ``registry``: the solver names, ``"auto"`` and calling one solver;
- ``clarabel_solver``: the pip Clarabel (faer) on that data;
- ``cvxopt_solver``: CVXOPT's ``conelp`` with the project's KKT solver;
- ``kkt``: that KKT solver, which exploits the LMIs' sparsity.

May import: :mod:`drake_sparse.common`.
"""
