"""``python -m drake_ibvs.cli``: the same as the ``drake-ibvs`` command."""

import sys

from drake_ibvs.cli import main

sys.exit(main())
