"""``python -m exohil``: the same as the ``exohil`` console script."""

import sys

from exohil.cli import main

sys.exit(main())
