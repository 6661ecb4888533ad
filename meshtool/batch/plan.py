"""Output names and the plan of a bake: which input writes which output, or why it cannot.

The naming rule (docs/bake.md): the output name is the input's path relative to the folder it
was found in, with the output format's extension appended unless the input already has it::

    cube.ply  -> cube.ply         cube.obj -> cube.obj.ply     cube.off -> cube.off.ply
    x.glb     -> x.glb            (--format glb) cube.ply -> cube.ply.glb

so two inputs that share a stem never collide, and a name never depends on which other files
exist (resume finds the same output on every run).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from ..errors import BadParameterError, UnsupportedFormatError
from ..io.remote import is_url
from ._bake import GLTF_FORMATS
from .inputs import InputFile, expand_inputs

__all__ = ["output_format", "output_name", "output_path_for", "PlanItem", "plan_batch",
           "path_key", "OUT_FORMATS"]

#: ``format=`` choices of a bake.
OUT_FORMATS = ("same", "ply", "glb", "gltf", "usd", "usda", "usdc")


def output_format(input_format: str, fmt: str | None) -> str:
    """The output format: ``fmt``, or for ``"same"`` glTF/GLB kept and anything else PLY."""
    if fmt in (None, "same"):
        return input_format if input_format in GLTF_FORMATS else "ply"
    if fmt not in OUT_FORMATS:
        raise BadParameterError(f"unknown output format {fmt!r}; choose ply, glb, gltf, usd, "
                                "usda, usdc or same")
    return fmt


def output_name(rel, input_format: str, fmt: str | None = "same") -> str:
    """The output's path relative to the output folder (posix), by the naming rule.

    >>> output_name("sub/cube.obj", "obj"), output_name("cube.PLY", "ply")
    ('sub/cube.obj.ply', 'cube.PLY')
    >>> output_name("x.glb", "glb"), output_name("cube.ply", "ply", "glb")
    ('x.glb', 'cube.ply.glb')
    """
    out_fmt = output_format(input_format, fmt)
    rel = PurePosixPath(str(rel).replace(os.sep, "/"))
    if rel.suffix.lower() == "." + out_fmt:
        return rel.as_posix()
    return f"{rel.as_posix()}.{out_fmt}"


def output_path_for(rel, outdir, input_format: str, fmt: str | None = "same"):
    """The output path under ``outdir`` (a Path, or a URL string for a URL folder)."""
    name = output_name(rel, input_format, fmt)
    if is_url(outdir):
        from ..io.remote import join
        return join(str(outdir), name)
    return Path(outdir) / name


def path_key(path) -> str:
    """What makes two inputs or outputs the same file: the URL, or the real local path."""
    return str(path) if is_url(path) else os.path.normcase(os.path.realpath(path))


@dataclass(frozen=True)
class PlanItem:
    """One input of a bake and its output (or the reason it has none)."""

    input: InputFile
    output: object | None     # Path, or a URL string
    error: str | None = None

    def __iter__(self):       # (input path, output, error), as plan_batch gave it before
        src = self.input.path
        return iter((src if is_url(src) else Path(src), self.output, self.error))

    def __getitem__(self, i):
        return tuple(self)[i]


def plan_batch(inputs, outdir, *, fmt: str = "same") -> list[PlanItem]:
    """Pair every input file with its output path, or with the reason it cannot have one.

    An input that does not exist, an unsupported extension, an output path that equals an
    input path (``-o`` is the input folder and the format is the same) and an output two
    inputs would share (only possible with odd names, e.g. ``a.obj`` and ``a.obj.ply``) are
    errors of that file.

    Returns
    -------
    list of PlanItem
        Unpacks as ``(input, output or None, error or None)``.
    """
    from ..io import format_of
    if fmt not in OUT_FORMATS:
        raise BadParameterError(f"unknown output format {fmt!r}; choose ply, glb, gltf, usd, "
                                "usda, usdc or same")
    found = expand_inputs(inputs, exclude=outdir)
    found.check_not_empty()
    input_keys = {path_key(f.path) for f in found.files if f.error is None}
    taken: dict = {}
    plan = []
    for f in found.files:
        if f.error is not None:
            plan.append(PlanItem(f, None, f.error))
            continue
        try:
            in_fmt = format_of(f.path)
        except UnsupportedFormatError as exc:
            plan.append(PlanItem(f, None, str(exc)))
            continue
        dst = output_path_for(f.rel, outdir, in_fmt, fmt)
        key = path_key(dst)
        if key in input_keys:
            plan.append(PlanItem(f, None, f"{f.path}: output path {dst} is an input; refusing "
                                          "to overwrite inputs (choose another -o or --format)"))
            continue
        if key in taken:
            plan.append(PlanItem(f, None, f"{f.path}: output path {dst} is also the output of "
                                          f"{taken[key]} (name collision)"))
            continue
        taken[key] = f.path
        plan.append(PlanItem(f, dst))
    return plan
