"""RTKLIB's ``rnx2rtkp`` as a comparator for ``coopnav solve ROVER --base BASE``.

A reference for the benchmark and the tests only: the application never runs it.  The
options file is written at run time (:func:`config_text`), every option documented, with
the settings that make the two solvers comparable: GPS L1+L2, the same elevation mask,
broadcast ephemeris, forward filter only, fix-and-hold, ratio 3.0, RTKLIB's default noise
(3 mm phase, code/phase ratio 100) and no dynamics (kinematic: the rover's position free
at every epoch).  :func:`run` solves, :func:`parse_pos` reads its output (ECEF, GPS week
and time of week), and :func:`figures` gives the figures the benchmark reports.
"""

from __future__ import annotations

import shutil
import subprocess
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from coopnav_mav.core.constants import SECONDS_PER_WEEK

RNX2RTKP = "rnx2rtkp"
MATCH_S = 0.5
"""Solutions of the two tools closer than this in time are one epoch."""
Q_FIX = 1
"""RTKLIB's solution quality flag of a fixed solution (2 float, 5 single)."""


def find_rnx2rtkp() -> str | None:
    """The path of ``rnx2rtkp`` on PATH (Debian's ``rtklib`` package), None without it."""
    return shutil.which(RNX2RTKP)


@dataclass(frozen=True, slots=True)
class Option:
    """One line of an rnx2rtkp options file: the option, its value, why it is set so."""

    key: str
    value: str
    why: str


def options_text(options: Sequence[Option], header: str = "") -> str:
    """An rnx2rtkp options file: ``key =value  # why`` per line.  RTKLIB 2.4.3 strips the
    comment and trailing blanks but not a blank after ``=`` (a value written ``= x`` is
    silently ignored), so the value follows ``=`` directly."""
    w = max(len(o.key) for o in options)
    lines = [f"# {header}\n"] if header else []
    return "".join(lines) + "".join(f"{o.key:<{w}s} ={o.value:<11s} # {o.why}\n" for o in options)


def rnx2rtkp(
    conf_text: str, files: Sequence[Path], out_pos: Path, timeout_s: float = 300.0
) -> Path:
    """``rnx2rtkp -k CONF -o OUT FILES...`` (rover obs, base obs, nav files), the options file
    written beside ``out_pos``.  ``FileNotFoundError`` when rnx2rtkp is not installed;
    ``RuntimeError`` with RTKLIB's last words when it refuses an option, fails or writes
    nothing."""
    exe = find_rnx2rtkp()
    if exe is None:
        raise FileNotFoundError(f"{RNX2RTKP} is not installed (Debian package rtklib)")
    out_pos = Path(out_pos)
    conf = out_pos.with_suffix(".conf")
    conf.write_text(conf_text)
    res = subprocess.run([exe, "-k", str(conf), "-o", str(out_pos), *map(str, files)],
                         capture_output=True, text=True, timeout=timeout_s, check=False)  # fmt: skip
    bad = [line for line in res.stderr.splitlines() if line.startswith("invalid option")]
    if bad:
        raise RuntimeError(f"{RNX2RTKP} refused {conf}: {bad[0]}")
    if res.returncode != 0 or not out_pos.exists():
        tail = (res.stderr or res.stdout).strip().splitlines()[-1:] or ["no output"]
        raise RuntimeError(f"{RNX2RTKP} failed ({res.returncode}): {tail[0][-200:]}")
    return out_pos


def options(static: bool, el_mask_deg: float) -> list[Option]:
    """Every setting of the real-data comparison (:func:`config_text`)."""
    rows = [
        ("pos1-posmode", "static" if static else "kinematic",
         "static: one position for the file; kinematic: a new position every epoch"),
        ("pos1-frequency", "l1+2", "GPS L1 and L2 (both files observe L1 C1 L2 P2)"),
        ("pos1-soltype", "forward", "a forward filter, as ours (no backward smoothing)"),
        ("pos1-elmask", f"{el_mask_deg:g}", "elevation mask (deg), the same as ours"),
        ("pos1-dynamics", "off", "no motion model: the kinematic position is free per epoch"),
        ("pos1-tidecorr", "off", "no earth tides (they cancel over a few km)"),
        ("pos1-ionoopt", "brdc", "broadcast ionosphere (relative mode: cancels in the DDs)"),
        ("pos1-tropopt", "saas", "Saastamoinen troposphere at each end, as ours"),
        ("pos1-sateph", "brdc", "broadcast ephemeris"),
        ("pos1-navsys", "1", "GPS only"),
        ("pos2-armode", "fix-and-hold", "integer fixing with the fix held, as ours"),
        ("pos2-arthres", "3", "ratio-test threshold 3.0"),
        ("pos2-arlockcnt", "0", "no lock count before an ambiguity may be fixed"),
        ("pos2-arelmask", "0", "every satellite above the mask may be fixed"),
        ("pos2-arminfix", "10", "fixed epochs before the fix is held"),
        ("pos2-elmaskhold", "0", "hold every fixed ambiguity"),
        ("pos2-aroutcnt", "5", "epochs of outage before an ambiguity is reset"),
        ("pos2-slipthres", "0.05", "geometry-free slip threshold (m)"),
        ("pos2-rejionno", "30", "innovations beyond 30 m rejected"),
        ("pos2-niter", "1", "one measurement update per epoch"),
        ("stats-eratio1", "100", "code/phase noise ratio on L1"),
        ("stats-eratio2", "100", "code/phase noise ratio on L2"),
        ("stats-errphase", "0.003", "phase noise, constant term (m)"),
        ("stats-errphaseel", "0.003", "phase noise, elevation term (m)"),
        ("stats-stdbias", "30", "initial ambiguity sigma (cycles)"),
        ("stats-prnbias", "0.0001", "ambiguity random walk (cycles/sqrt(s))"),
        ("ant2-postype", "rinexhead", "the base at its file's APPROX POSITION XYZ"),
        ("out-solformat", "xyz", "ECEF output"),
        ("out-outhead", "on", "a header (skipped by the reader)"),
        ("out-timesys", "gpst", "GPS time"),
        ("out-timeform", "tow", "GPS week and time of week"),
        ("out-solstatic", "all", "static: a solution at every epoch, not only the last"),
    ]  # fmt: skip
    return [Option(*r) for r in rows]


def config_text(static: bool, el_mask_deg: float) -> str:
    """The options file (``#`` comments are RTKLIB's)."""
    return options_text(options(static, el_mask_deg),
                        "rnx2rtkp options written by coopnav_tools.rtklib (a comparison run)")  # fmt: skip


@dataclass(frozen=True, slots=True, eq=False)
class PosSolution:
    """An ``rnx2rtkp`` solution file: one row per epoch."""

    t_gps_s: np.ndarray  # (N,) continuous GPS seconds
    ecef_m: np.ndarray  # (N, 3)
    q: np.ndarray  # (N,) quality: 1 fix, 2 float, 5 single
    ratio: np.ndarray  # (N,)


def parse_pos(text: str) -> PosSolution:
    """Rows of ``week tow x y z Q ns sdx sdy sdz sdxy sdyz sdzx age ratio``."""
    rows = [ln.split() for ln in text.splitlines() if ln.strip() and not ln.startswith("%")]
    a = np.array([[float(v) for v in r[:6]] + [float(r[-1])] for r in rows]).reshape(-1, 7)
    return PosSolution(
        a[:, 0] * SECONDS_PER_WEEK + a[:, 1], a[:, 2:5], a[:, 5].astype(int), a[:, 6]
    )


def run(
    rover: Path,
    base: Path,
    navs: Sequence[Path],
    static: bool,
    el_mask_deg: float,
    workdir: Path,
) -> tuple[PosSolution, float]:
    """Solve with ``rnx2rtkp``: ``(solution, wall seconds of the run)``.

    Raises ``FileNotFoundError`` when it is not installed, ``RuntimeError`` when it fails."""
    workdir = Path(workdir)
    mode = "static" if static else "kinematic"
    out = workdir / f"rnx2rtkp-{mode}.pos"
    t0 = time.perf_counter()
    rnx2rtkp(config_text(static, el_mask_deg), [rover, base, *navs], out)
    dt = time.perf_counter() - t0
    return parse_pos(out.read_text()), dt


def rms_3d_m(ecef_m: np.ndarray, ref_ecef_m: np.ndarray) -> float:
    """3-D RMS of positions about a reference point (NaN for none)."""
    d = np.asarray(ecef_m, dtype=float).reshape(-1, 3) - np.asarray(ref_ecef_m, dtype=float)
    return float(np.sqrt(np.mean(np.sum(d * d, axis=1)))) if len(d) else float("nan")


def epochwise_rms_m(
    t_gps_s: np.ndarray, ecef_m: np.ndarray, fixed: np.ndarray, other: PosSolution
) -> float:
    """3-D RMS of ``ecef_m - other`` at the epochs where both are fixed (times matched to
    :data:`MATCH_S`: the tools label an epoch with the rover's corrected time, which they
    estimate independently)."""
    t = np.asarray(t_gps_s, dtype=float)
    j = np.clip(np.searchsorted(other.t_gps_s, t), 1, max(other.t_gps_s.size - 1, 1))
    j = np.where(np.abs(other.t_gps_s[j - 1] - t) <= np.abs(other.t_gps_s[j] - t), j - 1, j)
    both = (
        np.asarray(fixed, bool) & (other.q[j] == Q_FIX) & (np.abs(other.t_gps_s[j] - t) <= MATCH_S)
    )
    d = np.asarray(ecef_m, dtype=float)[both] - other.ecef_m[j[both]]
    return float(np.sqrt(np.mean(np.sum(d * d, axis=1)))) if both.any() else float("nan")


def figures(
    epochs: int,
    kin_ecef_m: np.ndarray,
    kin_fixed: np.ndarray,
    static_ecef_m: np.ndarray,
    other_static_ecef_m: np.ndarray | None = None,
) -> dict[str, float]:
    """One tool's figures: ``fix_rate`` (fixed epochs over the ``epochs`` both files have),
    ``rms_fixed_vs_static_m`` (its fixed kinematic epochs about its own static fixed
    solution) and, given the other tool's static solution, ``rms_fixed_vs_other_static_m``
    and ``static_vs_other_m``."""
    fixed = np.asarray(kin_fixed, dtype=bool)
    out = {
        "epochs": float(epochs),
        "fixed_epochs": float(np.count_nonzero(fixed)),
        "fix_rate": float(np.count_nonzero(fixed)) / epochs if epochs else float("nan"),
        "rms_fixed_vs_static_m": rms_3d_m(np.asarray(kin_ecef_m)[fixed], static_ecef_m),
    }
    if other_static_ecef_m is not None:
        out["rms_fixed_vs_other_static_m"] = rms_3d_m(
            np.asarray(kin_ecef_m)[fixed], other_static_ecef_m
        )
        d = np.asarray(static_ecef_m, float) - np.asarray(other_static_ecef_m, float)
        out["static_vs_other_m"] = float(np.linalg.norm(d))
    return out
