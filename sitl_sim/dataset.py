"""Simulated data sets: every stream of a run (with truth and per-term errors) as flat arrays.

A :class:`Dataset` is a dict of numpy arrays with dotted keys, saved as one ``.npz``
(no pickles: strings are fixed-width unicode arrays).  Layout (``E`` GNSS epochs, ``N``
IMU samples, ``n`` observations of a receiver, ``U`` UWB ranges)::

    meta.scenario_json ()  meta.seed ()  meta.version ()
    imu.t_gps_s (N,)  imu.dt_s ()  imu.f_b_mps2 (N,3)  imu.w_ib_b_rps (N,3)
    imu.f_true_mps2  imu.w_true_rps  imu.accel_bias_mps2  imu.gyro_bias_rps      (N,3)
    truth_dense.uav.{pos_ecef_m, vel_ecef_mps, q_b2e_wxyz}      (N, .) at the IMU stamps
    gnss.R.{t_gps_s, seq, clock_m, clock_drift_mps} (E,)  gnss.R.start (E+1,) offsets
    gnss.R.{sat_id, pseudorange_m, carrier_cycles, doppler_hz, cn0_dbhz, wavelength_m,
            lock, slip, sat_pos_ecef_m (n,3), sat_vel_ecef_mps (n,3), sat_clock_m,
            range_m, tropo_m, iono_m, mp_code_m, noise_code_m, mp_phase_m, noise_phase_m,
            noise_doppler_hz, ambiguity_cycles, orbit_err_m (n,3), sat_clock_err_m, az_rad,
            el_rad, used}  (n,)
    gnss.R.{pseudorange_f2_m, carrier_f2_cycles, doppler_f2_hz, cn0_f2_dbhz, wavelength_f2_m,
            lock_f2, slip_f2, iono_f2_m, mp_code_f2_m, noise_code_f2_m, mp_phase_f2_m,
            noise_phase_f2_m, noise_doppler_f2_hz, ambiguity_f2_cycles, group_delay_f2_m}
            (n,)   the second band, in dual-frequency runs only
    fix.R.{fix_type, pos_ecef_m, vel_ecef_mps, clock_bias_m, pdop, hdop, vdop, hacc_m,
           vacc_m} (E, .)
    truth.R.{pos_ecef_m, vel_ecef_mps, q_b2e_wxyz, clock_bias_m, clock_drift_mps} (E, .)
    attitude.uav.euler_rad (E, 3)   the autopilot's roll/pitch/yaw (NED) reports
    ugv_state.{pos_ecef_m, vel_ecef_mps, mode, armed, target_pos_ecef_m (NaN: none)} (E, .)
    uwb.{t_gps_s, seq, range_m, range_sigma_m, anchor_pos_ecef_m, anchor_hacc_m,
         anchor_vacc_m, anchor_id, rx_power_dbm, fp_power_dbm, los, range_true_m, bias_m,
         noise_m, outlier_m} (U, .)

with ``R`` in ``uav``, ``ugv``.  ``gnss.R.used`` marks the satellites the standalone fix
used.  Per observation ``pseudorange_m - range_m == clock_m[epoch] - (sat_clock_m -
sat_clock_err_m) + tropo_m + iono_m + mp_code_m + noise_code_m`` (and on the second band
the same with its ``*_f2*`` terms plus ``group_delay_f2_m``; see :mod:`sitl_sim.receiver`):
``sat_clock_m`` is the broadcast clock, ``sat_clock_err_m`` its error, ``sat_pos_ecef_m -
orbit_err_m`` the true satellite position.

:meth:`Dataset.events` yields the same typed events, in the same order, as
:meth:`sitl_sim.world.World.events` for the same scenario and seed without commands.
"""

from __future__ import annotations

import zipfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from coopnav_mav.core.enums import VEHICLES
from coopnav_mav.core.spp import SppBatch
from coopnav_mav.core.types import (
    AttitudeReport,
    Event,
    GnssEpoch,
    ImuSample,
    StandaloneFix,
    Truth,
    UwbRange,
    VehicleState,
)
from sitl_sim.receiver import ObsBatch
from sitl_sim.scenario import Scenario, scenario_from_dict

VERSION = 2
_PER_OBS = (
    "pseudorange_m", "carrier_cycles", "doppler_hz", "cn0_dbhz", "lock", "slip",
    "sat_pos_ecef_m", "sat_vel_ecef_mps", "sat_clock_m", "range_m", "tropo_m", "iono_m",
    "mp_code_m", "noise_code_m", "mp_phase_m", "noise_phase_m", "noise_doppler_hz",
    "ambiguity_cycles", "orbit_err_m", "sat_clock_err_m", "az_rad", "el_rad",
)  # fmt: skip
_PER_OBS_F2 = (
    "pseudorange_f2_m", "carrier_f2_cycles", "doppler_f2_hz", "cn0_f2_dbhz", "lock_f2",
    "slip_f2", "iono_f2_m", "mp_code_f2_m", "noise_code_f2_m", "mp_phase_f2_m",
    "noise_phase_f2_m", "noise_doppler_f2_hz", "ambiguity_f2_cycles", "group_delay_f2_m",
)  # fmt: skip
_EPOCH_F2 = (
    "pseudorange_f2_m", "carrier_f2_cycles", "doppler_f2_hz", "cn0_f2_dbhz",
    "wavelength_f2_m", "lock_f2", "slip_f2",
)  # fmt: skip
_FIX = (
    "fix_type",
    "pos_ecef_m",
    "vel_ecef_mps",
    "clock_bias_m",
    "pdop",
    "hdop",
    "vdop",
    "hacc_m",
    "vacc_m",
)
LOS_CODE = {True: 1, False: 0, None: -1}


class DatasetError(ValueError):
    """A data-set file that is missing, unreadable or not a coopnav data set."""


def obs_table(
    ob: ObsBatch,
    sat_ids: tuple[str, ...],
    wavelength_m: np.ndarray,
    fx: SppBatch,
    wavelength_f2_m: np.ndarray | None = None,
) -> dict:
    """Flatten an (E, S) observation batch and its fixes into data-set columns (no prefix);
    a dual-frequency batch also gives the second band's (``wavelength_f2_m`` its
    wavelengths)."""
    vis = ob.visible
    E, S = vis.shape
    ids = np.broadcast_to(np.array(sat_ids), (E, S))
    t = {
        "t_gps_s": ob.t_gps_s.copy(),
        "seq": ob.seq.astype(np.int64),
        "clock_m": ob.clock_m.copy(),
        "clock_drift_mps": ob.clock_drift_mps.copy(),
        "start": np.concatenate(([0], np.cumsum(vis.sum(axis=1)))).astype(np.int64),
        "sat_id": ids[vis],
        "wavelength_m": np.broadcast_to(wavelength_m, (E, S))[vis],
        "used": fx.used[vis],
    }
    for k in _PER_OBS:
        t[k] = getattr(ob, k)[vis]
    if ob.pseudorange_f2_m is not None:
        t["wavelength_f2_m"] = np.broadcast_to(wavelength_f2_m, (E, S))[vis]
        for k in _PER_OBS_F2:
            t[k] = getattr(ob, k)[vis]
    fix = {k: getattr(fx, k).copy() for k in _FIX}
    return {"gnss": t, "fix": fix}


def concat_tables(parts: list[dict]) -> dict:
    """Join per-chunk tables of :func:`obs_table` (offsets shifted)."""
    if len(parts) == 1:
        return parts[0]
    out: dict = {"gnss": {}, "fix": {}}
    for k in parts[0]["gnss"]:
        if k == "start":
            starts, base = [np.zeros(1, np.int64)], 0
            for p in parts:
                starts.append(p["gnss"]["start"][1:] + base)
                base += p["gnss"]["start"][-1]
            out["gnss"][k] = np.concatenate(starts)
        else:
            out["gnss"][k] = np.concatenate([p["gnss"][k] for p in parts])
    for k in parts[0]["fix"]:
        out["fix"][k] = np.concatenate([p["fix"][k] for p in parts])
    return out


def gnss_event(g: dict, e: int, vehicle: str) -> GnssEpoch:
    a, b = int(g["start"][e]), int(g["start"][e + 1])
    return GnssEpoch(
        t_gps_s=float(g["t_gps_s"][e]),
        vehicle=vehicle,
        epoch_seq=int(g["seq"][e]),
        sat_ids=tuple(g["sat_id"][a:b].tolist()),
        pseudorange_m=g["pseudorange_m"][a:b],
        carrier_cycles=g["carrier_cycles"][a:b],
        doppler_hz=g["doppler_hz"][a:b],
        cn0_dbhz=g["cn0_dbhz"][a:b],
        wavelength_m=g["wavelength_m"][a:b],
        lock=g["lock"][a:b],
        slip=g["slip"][a:b],
        sat_pos_ecef_m=g["sat_pos_ecef_m"][a:b],
        sat_vel_ecef_mps=g["sat_vel_ecef_mps"][a:b],
        sat_clock_m=g["sat_clock_m"][a:b],
        **({k: g[k][a:b] for k in _EPOCH_F2} if "wavelength_f2_m" in g else {}),
    )


def fix_event(g: dict, f: dict, e: int, vehicle: str) -> StandaloneFix:
    a, b = int(g["start"][e]), int(g["start"][e + 1])
    used = g["used"][a:b]
    return StandaloneFix(
        t_gps_s=float(g["t_gps_s"][e]),
        vehicle=vehicle,
        fix_type=int(f["fix_type"][e]),
        pos_ecef_m=f["pos_ecef_m"][e],
        vel_ecef_mps=f["vel_ecef_mps"][e],
        clock_bias_m=float(f["clock_bias_m"][e]),
        pdop=float(f["pdop"][e]),
        hdop=float(f["hdop"][e]),
        vdop=float(f["vdop"][e]),
        hacc_m=float(f["hacc_m"][e]),
        vacc_m=float(f["vacc_m"][e]),
        sat_ids_used=tuple(g["sat_id"][a:b][used].tolist()),
    )


def truth_event(tr: dict, e: int, t_gps_s: float, vehicle: str) -> Truth:
    return Truth(
        t_gps_s=float(t_gps_s),
        vehicle=vehicle,
        pos_ecef_m=tr["pos_ecef_m"][e],
        vel_ecef_mps=tr["vel_ecef_mps"][e],
        q_b2e_wxyz=tr["q_b2e_wxyz"][e],
        clock_bias_m=float(tr["clock_bias_m"][e]),
        clock_drift_mps=float(tr["clock_drift_mps"][e]),
    )


def attitude_event(att: dict, e: int, t_gps_s: float) -> AttitudeReport:
    r, p, y = (float(v) for v in att["euler_rad"][e])
    return AttitudeReport(float(t_gps_s), "uav", r, p, y)


def state_event(st: dict, e: int, t_gps_s: float) -> VehicleState:
    tgt = st["target_pos_ecef_m"][e]
    return VehicleState(
        t_gps_s=float(t_gps_s),
        vehicle="ugv",
        pos_ecef_m=st["pos_ecef_m"][e],
        vel_ecef_mps=st["vel_ecef_mps"][e],
        mode=str(st["mode"][e]),
        armed=bool(st["armed"][e]),
        target_pos_ecef_m=None if not np.all(np.isfinite(tgt)) else tgt,
    )


def uwb_event(u: dict, i: int) -> UwbRange:
    """Range ``i`` as the radio reports it (its signal powers; the LOS flag is the
    simulator's own record and is not reported; a data set written before the powers were
    simulated has none: NaN)."""
    nan = np.full(len(u["t_gps_s"]), np.nan)
    return UwbRange(
        t_gps_s=float(u["t_gps_s"][i]),
        range_m=float(u["range_m"][i]),
        range_sigma_m=float(u["range_sigma_m"][i]),
        anchor_pos_ecef_m=u["anchor_pos_ecef_m"][i],
        anchor_hacc_m=float(u["anchor_hacc_m"][i]),
        anchor_vacc_m=float(u["anchor_vacc_m"][i]),
        anchor_id=int(u["anchor_id"][i]),
        rx_power_dbm=float(u.get("rx_power_dbm", nan)[i]),
        fp_power_dbm=float(u.get("fp_power_dbm", nan)[i]),
    )


def _sub(arrays: dict[str, np.ndarray], prefix: str) -> dict[str, np.ndarray]:
    p = prefix + "."
    return {k[len(p) :]: v for k, v in arrays.items() if k.startswith(p)}


class Dataset:
    """All streams of one run (module docstring for the keys).  Arrays are read-only."""

    REQUIRED = (
        "meta.scenario_json",
        "imu.t_gps_s",
        "gnss.uav.start",
        "gnss.ugv.start",
        "uwb.t_gps_s",
    )

    def __init__(self, arrays: dict[str, np.ndarray]):
        missing = [k for k in self.REQUIRED if k not in arrays]
        if missing:
            raise DatasetError(f"not a coopnav data set (missing {', '.join(missing)})")
        self.arrays = {}
        for k, v in arrays.items():
            a = np.asarray(v)
            a.flags.writeable = False
            self.arrays[k] = a
        self._scenario: Scenario | None = None

    def __getitem__(self, key: str) -> np.ndarray:
        return self.arrays[key]

    def __contains__(self, key: str) -> bool:
        return key in self.arrays

    def keys(self):
        return self.arrays.keys()

    @property
    def scenario(self) -> Scenario:
        if self._scenario is None:
            import json

            self._scenario = scenario_from_dict(json.loads(str(self.arrays["meta.scenario_json"])))
        return self._scenario

    @property
    def seed(self) -> int:
        return int(self.arrays["meta.seed"])

    def section(self, prefix: str) -> dict[str, np.ndarray]:
        """The arrays under ``prefix`` (e.g. ``"gnss.uav"``) without it."""
        return _sub(self.arrays, prefix)

    # --- files ---------------------------------------------------------------------------
    def save_npz(self, path: str | Path, compress: bool = False) -> None:
        """Write the data set (``OSError`` if the path is not writable)."""
        path = Path(path)
        saver = np.savez_compressed if compress else np.savez
        with open(path, "wb") as fh:
            saver(fh, **self.arrays)

    @classmethod
    def load_npz(cls, path: str | Path) -> Dataset:
        """Read a data set written by :meth:`save_npz` (:class:`DatasetError` otherwise)."""
        try:
            with np.load(path, allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}
        except FileNotFoundError as exc:
            raise DatasetError(f"{path}: no such file") from exc
        except (OSError, ValueError, zipfile.BadZipFile) as exc:
            raise DatasetError(f"{path}: not a readable .npz data set ({exc})") from exc
        return cls(arrays)

    # --- events --------------------------------------------------------------------------
    def events(self, duration_s: float | None = None) -> Iterator[Event]:
        """The run as typed events in :class:`~sitl_sim.world.World` order (module doc)."""
        sc = self.scenario
        per = int(round(sc.imu_hz / sc.gnss_hz))
        imu = self.section("imu")
        g = {r: self.section(f"gnss.{r}") for r in VEHICLES}
        f = {r: self.section(f"fix.{r}") for r in VEHICLES}
        tr = {r: self.section(f"truth.{r}") for r in VEHICLES}
        st = self.section("ugv_state")
        att = self.section("attitude.uav")
        uwb = self.section("uwb")
        uwb_at = {int(s): i for i, s in enumerate(uwb["seq"])}
        dt = float(imu["dt_s"])
        n = len(imu["t_gps_s"])
        if duration_s is not None:
            n = min(n, int(round(duration_s * sc.imu_hz)))
        for i in range(n):
            t = float(imu["t_gps_s"][i])
            yield ImuSample(t, dt, imu["f_b_mps2"][i], imu["w_ib_b_rps"][i])
            if (i + 1) % per:
                continue
            e = (i + 1) // per - 1
            if e >= len(g["uav"]["t_gps_s"]):
                continue
            for r in VEHICLES:
                yield truth_event(tr[r], e, t, r)
                if r == "uav" and att:
                    yield attitude_event(att, e, t)
                yield gnss_event(g[r], e, r)
                yield fix_event(g[r], f[r], e, r)
            yield state_event(st, e, t)
            if e in uwb_at:
                yield uwb_event(uwb, uwb_at[e])


def load_npz(path: str | Path) -> Dataset:
    """Module-level alias of :meth:`Dataset.load_npz`."""
    return Dataset.load_npz(path)
