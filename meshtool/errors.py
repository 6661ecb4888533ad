"""Errors raised by meshtool. Every message names the file (when there is one) and the problem."""

from __future__ import annotations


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
