"""`python -m jaxslip._cli ...`: the `jaxslip` command."""

from ._main import console_main

console_main()
