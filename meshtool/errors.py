"""Errors raised by meshtool. Every message names the file (when there is one) and the problem."""

from __future__ import annotations

#: Longest text of a value quoted in an error message (longer ones are cut).
MAX_VALUE_CHARS = 60


def describe_value(value, *, typed: bool = False) -> str:
    """A value for an error message: short, never an array's contents.

    Arrays (anything with ``shape`` and ``dtype``) are described by shape and dtype; other
    values by their repr, cut to :data:`MAX_VALUE_CHARS` characters (with ``typed``, after
    their type's name: ``"str 'abc'"``).

    >>> import numpy as np
    >>> describe_value(np.zeros((1000, 3)))
    'an array of shape (1000, 3), dtype float64'
    >>> describe_value("abc")
    "'abc'"
    """
    shape = getattr(value, "shape", None)
    dtype = getattr(value, "dtype", None)
    if shape is not None and dtype is not None:
        if tuple(shape) == () and hasattr(value, "item"):     # a numpy scalar: its value
            value = value.item()
        else:
            return f"an array of shape {tuple(shape)}, dtype {dtype}"
    if isinstance(value, (list, tuple, set, dict)) and len(value) > 8:
        return f"a {type(value).__name__} of {len(value)} items"
    text = repr(value)
    if len(text) > MAX_VALUE_CHARS:
        text = text[: MAX_VALUE_CHARS - 3] + "..."
    return f"{type(value).__name__} {text}" if typed else text


class MeshtoolError(Exception):
    """Base class of every error meshtool raises on purpose.

    Parameters
    ----------
    message : str
        What is wrong, in words a user can act on.
    path : str or os.PathLike, optional
        The file the error is about; when given, ``str(err)`` is ``"PATH: message"``.
    """

    def __init__(self, message: str, path=None):
        self.message = str(message)
        self.path = None if path is None else str(path)
        super().__init__(self.__str__())

    def __str__(self) -> str:
        return f"{self.path}: {self.message}" if self.path else self.message

    def with_path(self, path) -> "MeshtoolError":
        """Return a copy of this error that names ``path`` (keeps the subclass)."""
        err = type(self)(self.message, path)
        err.__cause__ = self.__cause__
        return err


class BadFileError(MeshtoolError):
    """A file cannot be read: missing, truncated, corrupt or of an unsupported kind."""


class UnsupportedFormatError(BadFileError):
    """The file extension or a required extension (e.g. Draco) is not supported."""


class BadMeshError(MeshtoolError):
    """The mesh read fine but cannot be processed (no faces, indices out of range, ...)."""


class BadParameterError(MeshtoolError, ValueError):
    """An option or a scene field has an invalid value."""


class ResourceError(MeshtoolError):
    """The job would exceed a resource limit (memory budget, disk)."""
