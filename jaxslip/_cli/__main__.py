"""`python -m jaxslip._cli ...`: the `jaxslip` command (guarded: importing it runs nothing)."""

from ._main import console_main

if __name__ == "__main__":
    console_main()
