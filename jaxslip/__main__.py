"""`python -m jaxslip ...`: the `jaxslip` command.

Guarded, so that importing this module (as a documentation builder or a package walker does)
does not run the command line on its own arguments."""

from ._cli import console_main

if __name__ == "__main__":
    console_main()
