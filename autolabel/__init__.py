"""autolabel: automatic labelling of optical motion-capture markers (after Holzreiter 2005)."""
from importlib.metadata import version

from autolabel.io import read_trial, trial_bytes, write_trial
from autolabel.model import Labeller, ModelFileError
from autolabel.trial import Trial, TrialError

__version__ = version("autolabel")
__all__ = ["Labeller", "ModelFileError", "Trial", "TrialError", "read_trial", "trial_bytes", "write_trial"]
