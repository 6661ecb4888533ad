"""Resources stay inside the asset: the one resolver for every file an input refers to.

glTF buffers and images, OBJ ``mtllib`` and ``map_*`` files, and PLY ``comment TextureFile``
lines name other files. An input may only read files inside its own folder, or inside a root
given with ``--asset-root``: a batch on a cluster over uploaded assets must not let one file
read whatever the worker can read (the issue that introduced this measured a glTF whose image
URI ``../../private/secret.png`` ended up embedded in the GLB output).

A reference is refused when it is

* an absolute path (``/etc/passwd``, ``C:\\x``, ``\\\\server\\share``);
* a URI with a scheme (``file:``, ``http:`` ...); glTF ``data:`` URIs are decoded by the glTF
  layer and never reach the resolver;
* a relative path whose ``..`` leave the root;
* a path that goes through a symlink to somewhere outside the root.

By default a refused reference fails the file (:class:`~meshtool.errors.BadFileError`, the
message names the reference and the root). With ``skip_outside=True`` it is listed in
:attr:`Resolver.dropped` instead and the caller leaves the reference out of the output.
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from urllib.parse import unquote

from .errors import BadFileError, BadParameterError

__all__ = ["Resolver", "ResourcePolicy", "read_file_bytes", "read_file_view"]

_SCHEME = re.compile(r"^[A-Za-z][A-Za-z0-9+.-]*:")


class ResourcePolicy:
    """Where an input's resources may come from (a small value record, picklable).

    Parameters
    ----------
    root : path, optional
        The folder every resource must lie in; default: the input's own folder.
    skip_outside : bool
        List refused references under ``dropped`` instead of failing the file.
    """

    __slots__ = ("root", "skip_outside")

    def __init__(self, root=None, skip_outside: bool = False):
        self.root = None if root is None else os.fspath(root)
        self.skip_outside = bool(skip_outside)

    def __repr__(self):
        return f"ResourcePolicy(root={self.root!r}, skip_outside={self.skip_outside})"

    def __eq__(self, other):
        return isinstance(other, ResourcePolicy) and (self.root, self.skip_outside) == \
            (other.root, other.skip_outside)

    def __hash__(self):
        return hash((self.root, self.skip_outside))

    def __getstate__(self):
        return (self.root, self.skip_outside)

    def __setstate__(self, state):
        self.root, self.skip_outside = state

    def resolver(self, input_path) -> "Resolver":
        """The resolver for one input file."""
        return Resolver(input_path, root=self.root, skip_outside=self.skip_outside)


class Resolver:
    """Resolve the references of one input file, inside its root.

    Parameters
    ----------
    input_path : path
        The file whose references are resolved (relative references start in its folder).
    root : path, optional
        The containment folder (default: the input's folder). The input itself must lie in it.
    skip_outside : bool
        Refused references are listed in :attr:`dropped` (and :meth:`resolve` returns None)
        instead of raising.

    Attributes
    ----------
    dropped : list of str
        One line per skipped reference: what it was and why.
    """

    def __init__(self, input_path, *, root=None, skip_outside: bool = False):
        self.input_path = os.fspath(input_path)
        self.base = os.path.dirname(os.path.abspath(self.input_path))
        self.root = os.path.realpath(self.base if root is None else os.fspath(root))
        self.skip_outside = bool(skip_outside)
        self.dropped: list[str] = []
        if root is not None:
            if not os.path.isdir(self.root):
                raise BadParameterError(f"--asset-root {os.fspath(root)} is not a folder")
            if not _inside(os.path.realpath(self.base), self.root):
                raise BadFileError(f"the input is outside the asset root {self.root}",
                                   self.input_path)

    def resolve(self, reference: str, what: str, *, decoded: bool = False,
                required: bool = False) -> Path | None:
        """The file a reference names, checked to lie inside the root.

        Parameters
        ----------
        reference : str
            As written in the file (a glTF URI is percent-decoded here unless ``decoded``).
        what : str
            What refers to it, for messages (``"image 0"``, ``"mtllib"``).
        decoded : bool
            ``reference`` is a plain path already (OBJ, PLY), not a URI.
        required : bool
            The file cannot do without it (a glTF buffer holds geometry): refused even with
            ``skip_outside``.

        Returns
        -------
        Path or None
            The resolved path (it may not exist: the caller reports a missing file), or None
            when the reference was refused and ``skip_outside`` is set.

        Raises
        ------
        BadFileError
            The reference leaves the root (absolute, a scheme, ``..``, a symlink out).
        """
        ref = str(reference)
        full, why = self.check(ref, decoded=decoded)
        if why is None:
            return full
        shown = ref if len(ref) <= 120 else ref[:117] + "..."
        if self.skip_outside and not required:
            self.dropped.append(f"{what} {shown!r}: {why} (skipped)")
            return None
        hint = ("it holds geometry and cannot be skipped" if required else
                "--skip-outside-resources drops such references")
        raise BadFileError(f"{what} refers to {shown!r}, which {why}; refused (resources must "
                           f"lie inside the input's folder or --asset-root; {hint})",
                           self.input_path)

    def check(self, reference: str, *, decoded: bool = False):
        """``(path, None)`` for a reference inside the root, ``(None, why)`` otherwise; records
        nothing and raises nothing."""
        ref = str(reference)
        why = self._refusal(ref, decoded)
        if why is not None:
            return None, why
        name = ref if decoded else unquote(ref)
        full = os.path.normpath(os.path.join(self.base, name))
        if _inside(os.path.realpath(full), self.root):
            return Path(full), None
        lexical = os.path.normpath(os.path.join(os.path.realpath(self.base), name))
        why = "goes through a symlink out of" if _inside(lexical, self.root) else "leaves"
        return None, f"{why} the asset folder {self.root}"

    def _refusal(self, ref: str, decoded: bool):
        if not ref:
            return "is empty"
        if "\0" in ref:
            return "holds a NUL character"
        if ref.startswith(("/", "\\")) or re.match(r"^[A-Za-z]:[\\/]", ref):
            return "is an absolute path"
        if not decoded and _SCHEME.match(ref):
            return f"is a URI with the scheme {ref.split(':', 1)[0]!r} (only data: is read)"
        if decoded and re.match(r"^[A-Za-z][A-Za-z0-9+.-]*://", ref):
            return "is a URI, not a relative path"
        return None

    def read(self, reference: str, what: str, *, decoded: bool = False,
             required: bool = False) -> bytes | None:
        """The bytes of a resolved reference (None when skipped).

        Raises
        ------
        BadFileError
            Refused (see :meth:`resolve`), missing or unreadable.
        """
        p = self.resolve(reference, what, decoded=decoded, required=required)
        if p is None:
            return None
        if not p.is_file():
            raise BadFileError(f"{what} file {reference!r} not found (looked for {p})",
                               self.input_path)
        try:
            return p.read_bytes()
        except OSError as err:
            raise BadFileError(f"{what} file {reference!r} cannot be read "
                               f"({err.strerror or err})", self.input_path) from err


def _inside(path: str, root: str) -> bool:
    path = os.path.normcase(path)
    root = os.path.normcase(root)
    return path == root or path.startswith(root.rstrip(os.sep) + os.sep)


#: From this size :func:`read_file_view` maps a file instead of reading it.
MAP_BYTES = 16 << 20


def read_file_view(path):
    """The whole content of ``path``, read-only: a memory map from :data:`MAP_BYTES` (no copy
    of the file; arrays read from it are views of the page cache), else bytes.

    For readers that only take ``len``, slices, ``np.frombuffer`` and ``struct`` of it (the
    PLY reader). At 21M faces (a 399 MB file) mapping it and gathering the face records
    took 0.08-0.12 s, reading it first 0.24-1.2 s (the copy's pages). The input is never
    written through the map; a file truncated by another program while it is read ends the
    reading process (SIGBUS), as with any mapped file.

    Raises
    ------
    BadFileError
        Missing, a folder, unreadable or empty.
    """
    import mmap
    p = os.fspath(path)
    try:
        size = os.path.getsize(p) if os.path.isfile(p) else 0
    except OSError:
        size = 0
    if size < MAP_BYTES:
        return read_file_bytes(p)
    try:
        with open(p, "rb") as fh:
            return mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ)
    except (OSError, ValueError):
        return read_file_bytes(p)        # the same errors, from the plain read


def read_file_bytes(path) -> bytes:
    """The whole content of ``path``.

    Raises
    ------
    BadFileError
        Missing, a folder, unreadable or empty.
    """
    p = os.fspath(path)
    if not os.path.exists(p):
        raise BadFileError("file not found", p)
    if os.path.isdir(p):
        raise BadFileError("is a directory, not a mesh file", p)
    try:
        with open(p, "rb") as fh:
            data = fh.read()
    except OSError as err:
        raise BadFileError(f"cannot read file ({err.strerror or err})", p) from err
    if not data:
        raise BadFileError("empty file (0 bytes)", p)
    return data
