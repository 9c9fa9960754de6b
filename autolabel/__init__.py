"""autolabel: automatic labelling of optical motion-capture markers (after Holzreiter 2005)."""
from importlib.metadata import version

from autolabel.model import Labeller, ModelFileError
from autolabel.trial import Trial, TrialError

__version__ = version("autolabel")
__all__ = ["Labeller", "ModelFileError", "Trial", "TrialError"]
