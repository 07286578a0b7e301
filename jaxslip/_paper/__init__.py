"""The paper's reproduction: the runs behind its figures and claims (`_jobs.py`), the figures
(`_figures.py`, drawn by the figure functions of `_plots.py`), the claims measured on the stored
runs (`_claims.py`, with the statistics of `_magnitude_statistics.py` and `_time_statistics.py`
on the `Curve`s of `_curve.py`, judged by the rules of `_verdicts.py`), the sensitivity study of
b and mu_0 (`_sensitivity.py`), the report (`_report.py`) and `reproduce`, which does it all
(`_reproduce.py`); and the comparison of the random-potential chain with the Carlson-Langer
chain against the rubber-sheet experiment (`_models.py`, `compare_models`).
"""

from ._jobs import Job as Job, paper_jobs as paper_jobs
from ._models import compare_models as compare_models
from ._plots import (
    plot_block_displacements as plot_block_displacements,
    plot_cumulative_displacement as plot_cumulative_displacement,
    plot_distribution_comparison as plot_distribution_comparison,
    plot_magnitude_time as plot_magnitude_time,
    plot_velocity_map as plot_velocity_map,
)
from ._reproduce import reproduce as reproduce
