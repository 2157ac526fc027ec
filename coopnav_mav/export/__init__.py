"""A run for the viewers people already have: ``coopnav run --export DIR``, ``coopnav demo
--export DIR`` and ``coopnav replay LOG --export DIR`` write, from the run's
:class:`~coopnav_mav.core.runrecord.RunRecord`:

=====================  ===============================================  =====================
file                   what                                             read by
=====================  ===============================================  =====================
``run.mcap``           LocationFix (``/uav/estimate``, ``/uav/truth``,  Foxglove, PlotJuggler
                       ``/ugv/reported``, ``/ugv/truth``), a SceneUpdate
                       of the map (``/map``, frame ``enu``), JSON
                       channels ``/nav/innovations``, ``/nav/gating``,
                       ``/planner`` (:mod:`.mcapfile`)
``uav.pos``,           RTKLIB solution files, ECEF (:mod:`.pos`); the   RTKLIB's rtkplot and
``ugv.pos``,           truth files only with the simulator's truth      pos2kml (Google Earth)
``truth_uav.pos``,
``truth_ugv.pos``
``run.geojson``        the tracks as LineStrings, the last positions    QGIS, geojson.io
                       as Points, lon/lat/ellipsoidal height
                       (:mod:`.tables`)
``run.csv``            one row per epoch (:mod:`.tables`)               any spreadsheet
=====================  ===============================================  =====================

MCAP needs the ``mcap`` and ``foxglove-sdk`` packages (``pip install 'coopnav[export]'``):
:func:`check_export` says so in one line before a run starts.  Every position is
WGS-84 with ellipsoidal heights (no geoid model anywhere in coopnav); times are GPS time in
the ``.pos`` files and the CSV, UNIX nanoseconds (UTC) in MCAP.
"""

from __future__ import annotations

import importlib.util
import os
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from coopnav_mav.cliutil import OutputError, UserError, check_dir_writable

if TYPE_CHECKING:
    from coopnav_mav.core.runrecord import RunRecord

PACKAGES = {"mcap": "mcap", "foxglove": "foxglove-sdk"}
"""Import name -> PyPI name of what the MCAP file needs (the ``export`` extra)."""
INSTALL_HINT = "pip install 'coopnav[export]'"


def missing_packages() -> list[str]:
    """The PyPI names of the MCAP packages that are not installed (checked without
    importing them)."""
    return [pypi for mod, pypi in PACKAGES.items() if importlib.util.find_spec(mod) is None]


def check_export(out_dir: str) -> None:
    """Before any work: the packages are there and ``out_dir`` can be written (created
    now); otherwise one line (:class:`~coopnav_mav.cliutil.UserError`)."""
    missing = missing_packages()
    if missing:
        raise UserError(f"--export needs the {' and '.join(missing)} package"
                        f"{'s' if len(missing) > 1 else ''}: {INSTALL_HINT}")  # fmt: skip
    check_dir_writable(out_dir)


@dataclass(frozen=True, slots=True)
class ExportFiles:
    """What :func:`write_export` wrote (paths) and skipped (file name -> why)."""

    written: tuple[str, ...] = ()
    skipped: dict[str, str] = field(default_factory=dict)


def write_export(record: RunRecord, out_dir: str) -> ExportFiles:
    """Every export of the module docstring that has data into ``out_dir`` (created).
    :class:`~coopnav_mav.cliutil.OutputError` when a file cannot be written."""
    from coopnav_mav.export import mcapfile, tables
    from coopnav_mav.export.tracks import tracks

    try:
        os.makedirs(out_dir, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create {out_dir}: {exc.strerror or exc}") from None
    tr = tracks(record)
    written: list[str] = []
    skipped: dict[str, str] = {}
    if not record.n_epochs:
        return ExportFiles((), {"*": "no epoch with a solution: nothing to export"})
    try:
        written.append(mcapfile.write_mcap(record, tr, os.path.join(out_dir, "run.mcap")))
        got, why = tables.write_pos_files(record, tr, out_dir)
        written += got
        skipped |= why
        written.append(tables.write_geojson(record, tr, os.path.join(out_dir, "run.geojson")))
        written.append(tables.write_csv(record, os.path.join(out_dir, "run.csv")))
    except OSError as exc:
        raise OutputError(f"cannot write into {out_dir}: {exc.strerror or exc}") from None
    return ExportFiles(tuple(written), skipped)
