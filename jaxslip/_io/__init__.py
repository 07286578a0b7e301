"""Results files (`.npz`): the format (`_format.py`), writing (`_save.py`), reading and replaying
(`_load.py`), the names of boundaries and initial states in them and on the command line
(`_names.py`), and what each model records (`_models.py`)."""

from ._format import FORMAT as FORMAT, FORMAT_VERSION as FORMAT_VERSION
from ._load import SavedRun as SavedRun, load_run as load_run, replay as replay
from ._models import MODELS as MODELS, law_from_name as law_from_name, model_of as model_of
from ._names import (
    BOUNDARIES as BOUNDARIES,
    INITIAL_KINDS as INITIAL_KINDS,
    boundary_from_name as boundary_from_name,
    boundary_name as boundary_name,
    initial_from_dict as initial_from_dict,
    initial_to_dict as initial_to_dict,
)
from ._save import run_meta as run_meta, save_run as save_run
