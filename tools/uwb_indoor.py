"""The Labyrinth indoor UWB data set (TU Chemnitz, CC BY-SA 4.0) through the companion, as
a real one that flies indoors is driven: ``coopnav experiment uwb-indoor``.

A small ground robot ranges, one anchor at a time (7.8 Hz in turn), to four UWB anchors at
surveyed positions in a 2.4 m x 2.4 m room; ground truth is given at every range.  The
data were made by nobody here, so the range update meets errors its own simulator did not
write.

The data go into the one feed every driver pushes into
(:class:`~coopnav_mav.core.feed.CompanionFeed`, :func:`~coopnav_mav.core.feed.drive`), as
a companion without a GNSS receiver would be given them:

* the room's frame is tied to the Earth at :data:`ORIGIN_LLA` (the data set states none;
  the companion's ``origin_lla``), so the anchors' surveyed (x, y, 0) metres are ECEF
  positions, as RANGING_BEACON carries them, and every solution is read back in the room;
* the start is a fix (``StandaloneFix``, as an external positioning system's GPS_RAW_INT
  or a surveyed start pad gives it): the weighted Gauss-Newton trilateration of the
  first cycle of four ranges, ``START_SIGMA_M`` per horizontal axis, on the floor;
* the ranges are ``UwbRange`` events to fixed anchors (no UGV: role ``absent``); without a
  GNSS receiver (``NavConfig.use_gnss`` False) each range's instant is an epoch, and every
  epoch's ``NavSolution`` is scored against the ground truth of its range.

The navigator is the flight one, configured for the room: the GNSS-free motion model (white
acceleration in the floor's plane, none across it: ``motion = "pv"``,
``pv_vertical_scale = 0``), moments curvature tracks (no satellites), the anchors'
positions exact (``uwb_anchor_mode = "off"``).

For comparison, in the same run: the textbook EKF (filterpy's ``ExtendedKalmanFilter``, the
row re-linearised at each estimate, no curvature state, the same motion model and gate)
and a snapshot trilateration of every cycle of four ranges.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from coopnav_mav.cliutil import UserError
from coopnav_mav.core.companion import CompanionConfig
from coopnav_mav.core.ekf import CHI2_1DOF_P999, CHI2_2DOF_P99
from coopnav_mav.core.feed import CompanionFeed, drive, instants
from coopnav_mav.core.frames import LocalFrame
from coopnav_mav.core.nav.config import NavConfig
from coopnav_mav.core.runrecord import solution_error
from coopnav_mav.core.sensor_specs import UwbSpec
from coopnav_mav.core.types import NavSolution, StandaloneFix, UwbRange

DATA_FILES = ("Indoor_UWB_Input.txt", "Indoor_UWB_GT.txt")
ACCEL_PSD_M2PS3 = 0.05
"""The robot's white-acceleration PSD in the floor's plane (a slow indoor robot)."""
SPEC = UwbSpec(nlos_bias_m=0.0, los_bias_m=0.0, filter_sigma_m=0.1, los_sigma_m=0.1,
               nlos_sigma_m=0.1, bias_state_sigma_m=0.3)  # fmt: skip
"""The data set states 0.01 m^2 for every range and no LOS/NLOS flag.  Its ranges are
longer than the truth by 0.05-0.3 m depending on the anchor (measured against the ground
truth): each anchor's offset is a state, prior sigma 0.3 m."""
ORIGIN_LLA = (50.8129, 12.9296, 300.0)
"""Where the room is tied to the Earth (lat_deg, lon_deg, h_m): TU Chemnitz's campus.  Any
origin would do: the room's vectors are the same anywhere."""
START_SIGMA_M = 0.3
"""The start's sigma per horizontal axis (and its velocity's, m/s): a trilateration of four
ranges at 0.1 m, the robot moving during them."""
START_BEFORE_S = 1e-3
"""The start fix comes this long before the first range."""
FLOOR_SIGMA_M = 1e-4
"""The robot's height above the anchors' plane, known: it drives on the floor."""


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


def companion_config() -> CompanionConfig:
    """The companion of the room (module docstring)."""
    nav = NavConfig(uwb=SPEC, uwb_anchor_mode="off", motion="pv", use_gnss=False,
                    pv_accel_psd_m2ps3=ACCEL_PSD_M2PS3, pv_vertical_scale=0.0,
                    init_vel_sigma_mps=START_SIGMA_M, tropo_q_m2ps=0.0)  # fmt: skip
    return CompanionConfig(nav=nav, ugv_role="absent", origin_lla=ORIGIN_LLA)


def _room(frame: LocalFrame, xy) -> np.ndarray:
    """A point of the room's floor, ECEF."""
    return frame.enu2ecef(np.array([xy[0], xy[1], 0.0]))


def events(data: IndoorData, frame: LocalFrame, start_xy: np.ndarray) -> list:
    """The start fix, then every range (module docstring), in time order."""
    # hacc is the horizontal radius: sigma sqrt(2) is START_SIGMA_M per axis
    start = StandaloneFix(float(data.t_s[0]) - START_BEFORE_S, "uav", 3, _room(frame, start_xy),
                          np.zeros(3), 0.0, math.nan, math.nan, math.nan,
                          START_SIGMA_M * math.sqrt(2.0), FLOOR_SIGMA_M)  # fmt: skip
    ranges = [
        UwbRange(float(data.t_s[i]), float(data.range_m[i]), math.sqrt(data.var_m2[i]),
                 _room(frame, data.anchor_xy_m[i]), 0.0, 0.0, int(data.anchor_id[i]))
        for i in range(len(data.t_s))
    ]  # fmt: skip
    return [start, *ranges]


def textbook_ekf(data: IndoorData, start_xy: np.ndarray) -> np.ndarray:
    """The textbook EKF's (x, y) after each range (module docstring), in the room: state
    (x, vx, y, vy), the same white acceleration and start, each range's row linearised at
    the estimate and gated at the navigator's 99.9 %."""
    from filterpy.common import Q_continuous_white_noise
    from filterpy.kalman import ExtendedKalmanFilter

    kf = ExtendedKalmanFilter(dim_x=4, dim_z=1)
    kf.x = np.array([start_xy[0], 0.0, start_xy[1], 0.0])
    kf.P = np.eye(4) * START_SIGMA_M**2
    t = float(data.t_s[0]) - START_BEFORE_S
    out = np.zeros((len(data.t_s), 2))
    for i in range(len(data.t_s)):
        dt = float(data.t_s[i]) - t
        t = float(data.t_s[i])
        kf.F = np.kron(np.eye(2), np.array([[1.0, dt], [0.0, 1.0]]))
        kf.Q = Q_continuous_white_noise(
            dim=2, dt=dt, spectral_density=ACCEL_PSD_M2PS3, block_size=2
        )
        kf.predict()
        d = kf.x[[0, 2]] - data.anchor_xy_m[i]
        rho = float(np.linalg.norm(d))
        H = np.array([[d[0] / rho, 0.0, d[1] / rho, 0.0]])
        R = np.array([[float(data.var_m2[i])]])
        y = float(data.range_m[i]) - rho
        if y * y <= CHI2_1DOF_P999 * float((H @ kf.P @ H.T + R)[0, 0]):
            kf.update(np.array([data.range_m[i]]), lambda _x, H=H: H,
                      lambda _x, rho=rho: np.array([rho]), R=R)  # fmt: skip
        out[i] = kf.x[[0, 2]]
    return out


def run_indoor(directory: str | Path) -> dict:
    data = load(directory)
    n0 = 4
    start = trilaterate(data.anchor_xy_m[:n0], data.range_m[:n0])
    # the companion, through its one feed: one epoch, one solution, per range
    feed = CompanionFeed(companion_config(), record=False)
    frame = feed.companion.frame
    if not np.all(np.isfinite(start)):
        raise DataError(f"{DATA_FILES[0]}: the first four ranges give no start position")
    sols = [next((o for o in fed.outputs if type(o) is NavSolution), None)
            for fed in drive(feed, instants(events(data, frame, start)))]  # fmt: skip
    if len(sols) != len(data.t_s) or None in sols:
        raise DataError(f"{DATA_FILES[0]}: {len(data.t_s)} ranges but {len(sols)} epochs "
                        "(ranges less than 5 ms apart share one)")  # fmt: skip
    est = np.array([frame.ecef2enu(s.pos_ecef_m)[:2] for s in sols])
    nees = np.zeros(len(sols))
    for i, s in enumerate(sols):
        e, _ = solution_error(s, _room(frame, data.truth_xy_m[i]))  # in the solution's ENU
        nees[i] = e[:2] @ np.linalg.solve(s.pos_cov_enu_m2[:2, :2], e[:2])
    counters = feed.companion.nav.counters
    ekf = textbook_ekf(data, start)
    # snapshot trilateration, one cycle of four ranges at a time
    snap = []
    for k in range(0, len(data.t_s) - 3, 4):
        sl = slice(k, k + 4)
        if len(set(data.anchor_id[sl])) == 4:
            snap.append(
                trilaterate(data.anchor_xy_m[sl], data.range_m[sl]) - data.truth_xy_m[k + 3]
            )
    skip = n0  # score from the first cycle on (the start used it)
    err = np.linalg.norm(est - data.truth_xy_m, axis=1)[skip:]
    err_ekf = np.linalg.norm(ekf - data.truth_xy_m, axis=1)[skip:]
    err_snap = np.linalg.norm(np.array(snap), axis=1)
    return {
        "data": "TU Chemnitz Labyrinth Indoor_UWB (libRSF), CC BY-SA 4.0",
        "ranges": int(len(data.t_s)),
        "duration_s": float(data.t_s[-1] - data.t_s[0]),
        "uwb_used": int(counters["uwb_used"]),
        "uwb_rejected": int(counters["uwb_rejected"]),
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
