"""The stages of `jaxslip.fit`, in the order they run; each takes what it needs from the ones
before it and hands on one object:

- `_prepare.py`: the arguments checked, before any simulation -> `FitProblem`;
- `_start.py`: the targets against the model's events at the start, and the checks of the targets
  against what the model reaches -> `Start`;
- `_loop.py`: the optimizer loop (one gradient estimate per ensemble and step) -> `FitPath`;
- `_final.py`: the averaged iterates and the final run there -> `FinalRun`;
- `_errors.py`: the standard errors, correlations and chi^2 -> `FitErrors`;
- `_report.py`: the warnings, notes and the `FitResult`.
"""

from ._errors import FitErrors as FitErrors, fit_errors as fit_errors, path_errors as path_errors
from ._final import FinalRun as FinalRun, final_run as final_run
from ._loop import FitPath as FitPath, optimize as optimize
from ._prepare import DEFAULT_BOUNDS as DEFAULT_BOUNDS, FitProblem as FitProblem, prepare as prepare
from ._report import fit_warnings as fit_warnings, report as report, target_fits as target_fits
from ._start import Start as Start, check_start as check_start, start as start
