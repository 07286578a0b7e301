"""The `jaxslip` command line: one module per command (`_run.py`, `_summary.py`, `_plot.py`,
`_scan.py` for `scan` and `plot-scan`, `_reproduce.py`, `_fit.py`), their shared helpers
(`_common.py`), and the parser and `main` (`_main.py`). `jaxslip._cli:console_main` is the
console script (`main`, then an exit without the interpreter's teardown). A thin shell over the
public API: strings become objects here, nothing else happens."""

from ._main import console_main as console_main, main as main
