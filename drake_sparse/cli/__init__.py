"""Layer 11, the ``drake-sparse`` command line.

- ``main``: the commands (``design``, ``study``, ``verify``, ``sweep``)
  and the entry point :func:`~drake_sparse.cli.main.main`;
- ``arguments``: their options and the checks made before any work.

May import: every layer. Nothing imports it.
"""
