"""The KKT solver for CVXOPT's ``conelp`` that exploits sparse LMI data.

- ``sparse_lmi_kkt``:
  :class:`~drake_sparse.solvers.kkt.sparse_lmi_kkt.SparseLmiKkt`, the
  factorisation CVXOPT calls;
- ``factor_solve``: the solve step of one factorisation;
- ``blocks``: one PSD block's part of the Schur complement;
- ``compress``: parallel columns of a block's coefficients;
- ``stacked_qr``: a QR factorisation of stacked row blocks.

May import: :mod:`drake_sparse.common` and its own modules.
"""
