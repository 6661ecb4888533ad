"""The batch engine every command runs on: inputs, plan, resume, executors, results, summary.

- :mod:`.inputs`: the one input expander (absolute local paths, missing inputs as failed
  files, ``"no mesh files found in ..."``);
- :mod:`.plan`: output names (``cube.obj`` -> ``cube.obj.ply``) and the plan of a bake;
- :mod:`.resume`: the manifest of written files and the check that outputs may be kept;
- :mod:`.engine`: :func:`run_files`, the one executor path (in process, the local pool,
  any ``concurrent.futures`` executor or Dask), progress, captured warnings;
- :mod:`.results`: :class:`FileResult`, merged warnings, ``summary.json``;
- :mod:`.bakefiles`: :func:`bake_files`.

The single-mesh bake is reached through :mod:`._bake` only.
"""

from __future__ import annotations

from .bakefiles import Job, bake_files, bake_one
from .engine import GROUP_BYTES, GROUP_FILES, SMALL_FILE_BYTES, default_jobs, group_by_size, \
    run_files
from .inputs import InputFile, InputSet, NoInputError, collect_inputs, expand_inputs, \
    input_bytes
from .plan import PlanItem, output_name, output_path_for, plan_batch
from .resume import MANIFEST_NAME, check_up_to_date, read_manifest
from .results import BAKED, FAILED, STATUSES, UP_TO_DATE, FileResult, merge_warnings, \
    write_summary

__all__ = ["bake_files", "bake_one", "Job", "run_files", "group_by_size", "default_jobs",
           "SMALL_FILE_BYTES", "GROUP_BYTES", "GROUP_FILES", "InputFile", "InputSet",
           "NoInputError", "expand_inputs", "collect_inputs", "input_bytes", "PlanItem", "output_name",
           "output_path_for", "plan_batch", "MANIFEST_NAME", "check_up_to_date",
           "read_manifest", "FileResult", "merge_warnings", "write_summary", "BAKED",
           "UP_TO_DATE", "FAILED", "STATUSES"]
