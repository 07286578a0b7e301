"""Parameter scans: `scan` (`_scan.py`) cuts a grid of points (`_points.py`) into tasks of
compiled calls (`_tasks.py`), runs them here or on an executor (`_executor.py`; one pinned
worker process per core: `_workers.py`), keeps every finished task in a resumable store
(`_store.py`), and writes one netCDF dataset (`_dataset.py`), drawn as a phase diagram by
`plot_scan` (`_plot.py`). Options: `_options.py`; the progress bar: `_progress.py`.
"""

from ._executor import ScanTaskError as ScanTaskError
from ._options import (
    ScanBatching as ScanBatching,
    ScanRegimes as ScanRegimes,
    ScanStatistics as ScanStatistics,
)
from ._plot import plot_scan as plot_scan
from ._scan import scan as scan
from ._store import ScanConfigurationError as ScanConfigurationError, store_path as store_path
from ._tasks import MEMBERS_PER_DEVICE as MEMBERS_PER_DEVICE
from ._workers import (
    MEMBERS_PER_WORKER as MEMBERS_PER_WORKER,
    CpuWorkers as CpuWorkers,
    WorkerLostError as WorkerLostError,
)
