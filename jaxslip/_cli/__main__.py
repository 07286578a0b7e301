"""`python -m jaxslip._cli ...`: the `jaxslip` command."""

import sys

from ._main import main

sys.exit(main())
