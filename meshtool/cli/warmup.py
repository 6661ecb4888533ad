"""``meshtool warmup``: compile ahead of time every numba kernel the commands use.

numba compiles a kernel on its first call for each argument type signature and caches the
machine code on disk (docs/numerics.md, "Cold start"); a first bake on a machine with an empty
cache spends most of its time compiling. ``warmup`` runs each command once on small meshes it
makes itself (an icosphere as PLY without normals, so that normals are computed and split at
creases, as PLY with normals, and as GLB; a box, whose corners split), with the numpy
stand-ins for uncached kernels turned off, so that every specialization those runs use is
compiled and in the cache afterwards. ``scripts/setup.sh`` runs it after installing; the
Dask worker plugin runs it on every worker that joins (a no-op in milliseconds where the cache
is already filled).
"""

from __future__ import annotations

import contextlib
import tempfile
import time
from pathlib import Path

import click

__all__ = ["command", "warm", "COMMANDS"]

#: The commands warmed, each as argument lists run in this process (``{d}``: a temporary
#: folder holding the meshes).
COMMANDS = {
    "bake": [["bake", "{d}/smooth.ply", "{d}/normals.ply", "{d}/sphere.glb", "{d}/box.ply", "-o",
              "{d}/baked", "-q"]],
    "lod": [["lod", "{d}/smooth.ply", "-o", "{d}/lod.json", "-q"]],
    "report": [["report", "{d}/normals.ply", "-o", "{d}/report", "-q"]],
    "render": [["render", "{d}/smooth.ply", "-o", "{d}/render.png", "--size", "32x32",
                "--method", "adaptive"]],
}


def _meshes(folder: Path) -> None:
    import trimesh
    m = trimesh.creation.icosphere(subdivisions=2)
    m.export(folder / "smooth.ply", include_attributes=False)          # no normals
    m.export(folder / "normals.ply", vertex_normal=True)
    m.export(folder / "sphere.glb")
    # right-angled edges: corners split at the default crease angle (the vertex split kernel)
    trimesh.creation.box().export(folder / "box.ply", include_attributes=False)


def warm(commands=tuple(COMMANDS), *, log=None) -> dict:
    """Run ``commands`` (names of :data:`COMMANDS`) once on small meshes, compiling every
    kernel they use into numba's cache; returns name -> seconds.

    Raises
    ------
    click.ClickException
        A command that failed (its message).
    """
    from ..kernels import jit
    from . import cli
    seconds = {}
    before = jit.COLD_FACES
    jit.COLD_FACES = 0                           # compile even for these small meshes
    try:
        with tempfile.TemporaryDirectory(prefix="meshtool-warmup-") as tmp:
            _meshes(Path(tmp))
            for name in commands:
                t = time.perf_counter()
                for argv in COMMANDS[name]:
                    with contextlib.redirect_stdout(None):
                        code = cli.main([a.format(d=tmp) for a in argv], prog_name="meshtool",
                                        standalone_mode=False)
                    if code not in (None, 0):
                        raise click.ClickException(f"warmup: meshtool {name} exited {code}")
                seconds[name] = time.perf_counter() - t
                if log:
                    log(f"warmup: {name} {seconds[name]:.1f} s")
    finally:
        jit.COLD_FACES = before
    return seconds


@click.command(name="warmup", context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--commands", default=",".join(COMMANDS), show_default=True,
              help="Commands whose kernels to compile, comma separated.")
@click.option("-q", "--quiet", is_flag=True, help="Print nothing but errors.")
def command(commands, quiet):
    """Compile the compiled kernels of bake, lod, report and render into numba's cache.

    Run once per machine (scripts/setup.sh does), or where NUMBA_CACHE_DIR points to a new
    folder; later runs find the cache and take well under a second.
    """
    names = [c.strip() for c in commands.split(",") if c.strip()]
    bad = [c for c in names if c not in COMMANDS]
    if bad or not names:
        raise click.BadParameter(f"{', '.join(bad) or 'none given'} (choose from "
                                 f"{', '.join(COMMANDS)})", param_hint="--commands")
    t = time.perf_counter()
    warm(names, log=None if quiet else click.echo)
    if not quiet:
        click.echo(f"warmup: done in {time.perf_counter() - t:.1f} s")
