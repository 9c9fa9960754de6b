"""autolabel: automatic labelling of optical motion-capture markers (after Holzreiter 2005).

Names are imported on first use (PEP 562), so that `import autolabel` stays cheap: reading a
file needs neither numba nor the network, and only training imports torch.
"""
from importlib import import_module

_HOMES = {
    "Labeller": "autolabel.model", "ModelFileError": "autolabel.model", "NotFittedError": "autolabel.model",
    "LabelOptions": "autolabel.params", "ParameterError": "autolabel.params", "TrainingParams": "autolabel.params",
    "Trial": "autolabel.trial", "TrialError": "autolabel.trial",
    "read_trial": "autolabel.io", "trial_bytes": "autolabel.io", "write_trial": "autolabel.io",
}
__all__ = sorted(_HOMES)


def __getattr__(name: str):
    if name in _HOMES:
        return getattr(import_module(_HOMES[name]), name)
    if name == "__version__":
        from importlib.metadata import version

        return version("autolabel")
    raise AttributeError(f"module 'autolabel' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_HOMES])
