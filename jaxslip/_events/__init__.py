"""Slip events: the `Events` of a run and the options of their detection, and the streaming
detector that finds them chunk by chunk (`_detector.py`, from runs of slipping points, `_runs.py`,
linked into clusters, `_clusters.py`), or in a whole trajectory at once (`_trajectory.py`); for
the Carlson-Langer chain also the Carlson-Langer reading, from its onsets and stops
(`_carlson_langer.py`).

Host-side NumPy: the integrator hands over displacements (or their slip summary) per chunk.
"""

from ._carlson_langer import CarlsonLangerDetector as CarlsonLangerDetector
from ._detector import (
    EnsembleEventDetector as EnsembleEventDetector,
    EventDetector as EventDetector,
)
from ._events import Events as Events, by_member as by_member, split_by_member as split_by_member
from ._options import READINGS as READINGS, EventOptions as EventOptions
from ._runs import SlotSums as SlotSums
from ._trajectory import detect_events as detect_events, label_points as label_points
