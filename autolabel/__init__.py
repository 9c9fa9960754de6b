"""autolabel: automatic labelling of optical motion-capture markers (after Holzreiter 2005)."""
from autolabel.trial import Trial, TrialError

__all__ = ["Trial", "TrialError"]
