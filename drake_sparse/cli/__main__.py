"""``python -m drake_sparse.cli``: the ``drake-sparse`` command."""

import sys

from drake_sparse.cli.main import main

sys.exit(main())
