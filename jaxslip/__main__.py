"""`python -m jaxslip ...`: the `jaxslip` command."""

import sys

from ._cli import main

sys.exit(main())
