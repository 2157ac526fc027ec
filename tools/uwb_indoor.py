"""The Labyrinth indoor UWB data set (TU Chemnitz, CC BY-SA 4.0) through the navigator's own
UWB range update, in 2-D: ``coopnav experiment uwb-indoor``.

A small ground robot ranges, one anchor at a time (7.8 Hz in turn), to four UWB anchors at
surveyed positions in a 2.4 m x 2.4 m room; ground truth is given at every range.  The
data were made by nobody here, so the range update meets errors its own simulator did not
write.  The filter is the navigator's pieces, unchanged: :class:`~coopnav_mav.core.nav.uwb.
UwbFusion` (curvature state per anchor, carried exactly between lines of sight) on a
:class:`~coopnav_mav.core.nav.state.FilterState` with the GNSS-free motion model
:class:`~coopnav_mav.core.nav.motion.PvMotion` (white acceleration in the floor's plane, none
across it).  The vectors are the room's own (x, y, 0) metres -- the update is
frame-agnostic vector algebra -- and the anchors' positions are exact (``uwb_anchor_mode =
"off"``).  Start: a weighted Gauss-Newton trilateration of the first cycle of four ranges.

For comparison, in the same run: the textbook EKF (the row re-linearised at each estimate,
no curvature state) and a snapshot trilateration of every cycle of four ranges.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from coopnav_mav.cliutil import UserError
from coopnav_mav.core.ekf import CHI2_1DOF_P999, CHI2_2DOF_P99, ErrorState, scalar_update
from coopnav_mav.core.nav.config import NavConfig
from coopnav_mav.core.nav.hypotheses import Hypothesis
from coopnav_mav.core.nav.motion import PvMotion
from coopnav_mav.core.nav.state import COUNTERS, FilterState
from coopnav_mav.core.nav.uwb import UwbFusion
from coopnav_mav.core.process import CLK, N_CORE, POS, VEL
from coopnav_mav.core.sensor_specs import UwbSpec
from coopnav_mav.core.types import UwbRange

DATA_FILES = ("Indoor_UWB_Input.txt", "Indoor_UWB_GT.txt")
ACCEL_PSD_M2PS3 = 0.05
"""The robot's white-acceleration PSD in the floor's plane (a slow indoor robot)."""
SPEC = UwbSpec(nlos_bias_m=0.0, los_bias_m=0.0, filter_sigma_m=0.1, los_sigma_m=0.1,
               nlos_sigma_m=0.1, bias_state_sigma_m=0.3)  # fmt: skip
"""The data set states 0.01 m^2 for every range and no LOS/NLOS flag.  Its ranges are
longer than the truth by 0.05-0.3 m depending on the anchor (measured against the ground
truth): each anchor's offset is a state, prior sigma 0.3 m."""


class DataError(UserError, ValueError):
    """A missing or malformed data file (one line)."""


@dataclass(frozen=True, slots=True, eq=False)
class IndoorData:
    t_s: np.ndarray  # (N,) range times
    range_m: np.ndarray
    var_m2: np.ndarray
    anchor_xy_m: np.ndarray  # (N, 2)
    anchor_id: np.ndarray
    truth_xy_m: np.ndarray  # (N, 2) ground truth at the range times


def load(directory: str | Path) -> IndoorData:
    d = Path(directory)
    try:
        inp = (d / DATA_FILES[0]).read_text().splitlines()
        gt = (d / DATA_FILES[1]).read_text().splitlines()
    except OSError as exc:
        raise DataError(f"{d}: cannot read the data set ({exc.strerror}: {exc.filename})") from None
    rows, truth = [], {}
    for k, line in enumerate(inp, 1):
        f = line.split()
        if f and f[0] == "range2":
            try:
                rows.append([float(v) for v in f[1:7]])
            except ValueError:
                raise DataError(f"{DATA_FILES[0]} line {k}: not a range2 record") from None
    for k, line in enumerate(gt, 1):
        f = line.split()
        if f and f[0] == "point2":
            try:
                truth[round(float(f[1]), 6)] = (float(f[2]), float(f[3]))
            except ValueError:
                raise DataError(f"{DATA_FILES[1]} line {k}: not a point2 record") from None
    if not rows:
        raise DataError(f"{d / DATA_FILES[0]}: no range2 records")
    a = np.array(rows)
    try:
        xy = np.array([truth[round(t, 6)] for t in a[:, 0]])
    except KeyError as exc:
        raise DataError(f"{DATA_FILES[1]}: no ground truth at t = {exc.args[0]}") from None
    return IndoorData(a[:, 0], a[:, 1], a[:, 2], a[:, 3:5], a[:, 5].astype(int), xy)


def _xyz(xy) -> np.ndarray:
    return np.array([xy[0], xy[1], 0.0])


def trilaterate(anchors_xy: np.ndarray, ranges_m: np.ndarray, x0=None) -> np.ndarray:
    """Gauss-Newton position (x, y) from ranges to known anchors (2-D)."""
    x = np.mean(anchors_xy, axis=0) if x0 is None else np.array(x0, float)
    for _ in range(20):
        d = x - anchors_xy
        rho = np.linalg.norm(d, axis=1)
        J = d / rho[:, None]
        dx = np.linalg.lstsq(J, ranges_m - rho, rcond=None)[0]
        x = x + dx
        if np.linalg.norm(dx) < 1e-6:
            break
    return x


def _ranges(data: IndoorData):
    for i in range(len(data.t_s)):
        yield i, UwbRange(
            float(data.t_s[i]), float(data.range_m[i]), math.sqrt(data.var_m2[i]),
            _xyz(data.anchor_xy_m[i]), 0.0, 0.0, int(data.anchor_id[i]),
        )  # fmt: skip


def _filter(data: IndoorData, start_xy: np.ndarray) -> FilterState:
    cfg = NavConfig(uwb=SPEC, uwb_anchor_mode="off", motion="pv", pv_accel_psd_m2ps3=ACCEL_PSD_M2PS3,
                    tropo_q_m2ps=0.0)  # fmt: skip
    P0 = np.eye(N_CORE) * 1e-8
    P0[POS, POS] = np.diag([0.3**2, 0.3**2, 1e-8])
    P0[VEL, VEL] = np.diag([0.3**2, 0.3**2, 1e-8])
    P0[CLK, CLK] = 1.0
    motion = PvMotion(cfg, float(data.t_s[0]) - 1e-3, _xyz(start_xy), np.zeros(3), axes=(1, 1, 0))
    return FilterState(cfg, ErrorState(P0), motion, dict.fromkeys(COUNTERS, 0))


def run_indoor(directory: str | Path) -> dict:
    data = load(directory)
    n0 = 4
    start = trilaterate(data.anchor_xy_m[:n0], data.range_m[:n0])
    # the navigator's range update
    fs = _filter(data, start)
    uwb = UwbFusion(fs)
    est = np.zeros((len(data.t_s), 2))
    nees = np.zeros(len(data.t_s))
    for i, u in _ranges(data):
        Hypothesis(fs, None, uwb).fuse(u)  # the navigator's path: propagate, then update
        p = fs.motion.pos()[:2]
        est[i] = p
        e = data.truth_xy_m[i] - p
        nees[i] = e @ np.linalg.solve(fs.es.P[POS, POS][:2, :2], e)
    # the textbook EKF on the same motion model
    fe = _filter(data, start)
    ekf = np.zeros_like(est)
    for i, u in _ranges(data):
        fe.propagate_to(u.t_gps_s)
        d = fe.motion.pos() - u.anchor_pos_ecef_m
        h = np.zeros(fe.es.n)
        h[POS] = d / np.linalg.norm(d)
        res = scalar_update(fe.es.P, h, u.range_m - float(np.linalg.norm(d)), 0.01, CHI2_1DOF_P999)
        fe.es.P = res.P
        fe.feedback(res.dx)
        ekf[i] = fe.motion.pos()[:2]
    # snapshot trilateration, one cycle of four ranges at a time
    snap, snap_t = [], []
    for k in range(0, len(data.t_s) - 3, 4):
        sl = slice(k, k + 4)
        if len(set(data.anchor_id[sl])) == 4:
            snap.append(
                trilaterate(data.anchor_xy_m[sl], data.range_m[sl]) - data.truth_xy_m[k + 3]
            )
            snap_t.append(data.t_s[k + 3])
    skip = n0  # score from the first cycle on (the start used it)
    err = np.linalg.norm(est - data.truth_xy_m, axis=1)[skip:]
    err_ekf = np.linalg.norm(ekf - data.truth_xy_m, axis=1)[skip:]
    err_snap = np.linalg.norm(np.array(snap), axis=1)
    return {
        "data": "TU Chemnitz Labyrinth Indoor_UWB (libRSF), CC BY-SA 4.0",
        "ranges": int(len(data.t_s)),
        "duration_s": float(data.t_s[-1] - data.t_s[0]),
        "uwb_used": int(fs.counters["uwb_used"]),
        "uwb_rejected": int(fs.counters["uwb_rejected"]),
        "rms_2d_m": float(np.sqrt(np.mean(err**2))),
        "max_2d_m": float(np.max(err)),
        "nees_2dof_in_99pc": float(np.mean(nees[skip:] < CHI2_2DOF_P99)),
        "ekf_rms_2d_m": float(np.sqrt(np.mean(err_ekf**2))),
        "trilateration_rms_2d_m": float(np.sqrt(np.mean(err_snap**2))),
        "_t": data.t_s,
        "_est": est,
        "_truth": data.truth_xy_m,
    }


def add_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--data", metavar="DIR", required=True, help="folder with Indoor_UWB_Input.txt and _GT.txt"
    )
    p.add_argument("--json", metavar="FILE", help="write the result as JSON")
    p.add_argument("--plot", metavar="FILE.png", help="the estimated and true paths")


def plot_indoor(res: dict, path: str) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6, 6), dpi=120)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    ax.plot(*res["_truth"].T, "k-", lw=1, label="ground truth")
    ax.plot(*res["_est"].T, "C0.-", ms=2, lw=0.7, label=f"UWB update (RMS {res['rms_2d_m']:.3f} m)")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    from coopnav_tools.outputs import save_figure

    save_figure(fig, path)
