"""Results files (`.npz`): the format (`_format.py`), writing (`_save.py`), reading and replaying
(`_load.py`), the names of boundaries and initial states in them and on the command line
(`_names.py`), and what each model records (`_models.py`)."""

from ._format import FORMAT as FORMAT
from ._format import FORMAT_VERSION as FORMAT_VERSION
from ._load import SavedRun as SavedRun
from ._load import load_run as load_run
from ._load import replay as replay
from ._models import MODELS as MODELS
from ._models import law_from_name as law_from_name
from ._models import model_of as model_of
from ._names import BOUNDARIES as BOUNDARIES
from ._names import INITIAL_KINDS as INITIAL_KINDS
from ._names import boundary_from_name as boundary_from_name
from ._names import boundary_name as boundary_name
from ._names import initial_from_dict as initial_from_dict
from ._names import initial_to_dict as initial_to_dict
from ._save import run_meta as run_meta
from ._save import save_run as save_run
