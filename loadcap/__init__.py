"""loadcap: dynamic load carrying capacity of robot arms."""

from .errors import FrameNotFound, InputError, LimitError, LoadcapError, ModelError, SolverError

__version__ = "0.1.0"

__all__ = [
    "FrameNotFound",
    "InputError",
    "LimitError",
    "LoadcapError",
    "ModelError",
    "SolverError",
    "__version__",
]
