"""Exceptions raised by loadcap.

Malformed input raises one of these; a well-posed problem that turns out hard or
impossible is *not* an exception but a :class:`~loadcap.result.PayloadResult` whose
``status`` says what happened.  Every message says what is wrong and how to fix it.
"""

from __future__ import annotations


class LoadcapError(Exception):
    """Base class of every error loadcap raises on purpose."""


class InputError(LoadcapError, ValueError):
    """A value given by the user (argument, task-file key, CLI option) is invalid."""


class ModelError(LoadcapError):
    """A robot description (URDF) cannot be turned into a serial-arm model."""


class FrameNotFound(ModelError, KeyError):
    """A frame name that the model does not have; the message lists those it has."""

    def __init__(self, name: str, available: list[str], what: str = "frame") -> None:
        self.name = name
        self.available = list(available)
        self.what = what
        shown = ", ".join(self.available)
        super().__init__(f"unknown {what} {name!r}; the model has: {shown}")

    def __reduce__(self):  # pickles (to and from other processes) with its own arguments
        return (type(self), (self.name, self.available, self.what))

    def __str__(self) -> str:  # KeyError would otherwise quote the message
        return str(self.args[0])


class LimitError(ModelError):
    """A joint limit that the chosen actuator model needs is missing or absurd."""


class SolverError(LoadcapError):
    """An LP back-end failed or is unknown; wraps the back-end's own exception."""
