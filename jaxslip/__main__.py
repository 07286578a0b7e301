"""`python -m jaxslip ...`: the `jaxslip` command."""

from ._cli import console_main

console_main()
