"""The simulated world: one GPS-time clock driving the UAV (trajectory, IMU, GNSS), the UGV
(open-sky GNSS, its own navigation solution, GUIDED motion) and the UWB radios, emitting one
time-ordered event stream.

Time: tick ``k`` is ``t_gps_s = t_start_gps_s + k / imu_hz``.  Each :meth:`World.step`
advances one tick and returns the events stamped at the new time, in this order::

    ImuSample                                           every tick
    Truth(uav), AttitudeReport(uav),                    every imu_hz/gnss_hz ticks
    GnssEpoch(uav), StandaloneFix(uav),
    Truth(ugv), GnssEpoch(ugv), StandaloneFix(ugv), VehicleState(ugv),
    UwbRange                                            every gnss_hz/uwb_hz epochs, in range

GNSS epoch ``seq`` 0 is at ``t_start + 1/gnss_hz``.  The UAV's trajectory, IMU and GNSS do
not depend on the UGV, so they are computed vectorised in blocks of ``CHUNK_S`` seconds;
the UGV moves per GNSS epoch from the commands given since the previous epoch
(:meth:`World.command`, applied at the next epoch, so a planner answering epoch ``k`` moves
the UGV for epoch ``k + 1``), steering on its navigation solution of epoch ``k``
(:class:`~sitl_sim.ugv.UgvNav`).  The UGV's VehicleState and the UWB beacon's position are
that solution; its GnssEpoch and StandaloneFix are the raw receiver's.  There is no
failsafe in the world (an in-process run has no heartbeats; the MAVLink endpoint has
Rover's GCS failsafe).  :func:`generate` is the same computation over the whole run
at once (no commands: the UGV holds its start), returning a
:class:`~sitl_sim.dataset.Dataset`.

The world never reads the wall clock; seeds: :mod:`sitl_sim.errors`.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterator

import numpy as np
from scipy.spatial.transform import Rotation

from coopnav_mav.core import masks
from coopnav_mav.core.frames import R_ned2ecef
from coopnav_mav.core.orbits import GLONASS_NOMINAL_CHANNEL, nominal_for
from coopnav_mav.core.spp import spp_batch
from coopnav_mav.core.types import Event, ImuSample, Truth, UgvGoto, UgvHold
from sitl_sim import dataset as ds
from sitl_sim.errors import AhrsModel, OrbitErrorModel, stream
from sitl_sim.imu import ImuModel
from sitl_sim.orbits import NominalSky
from sitl_sim.receiver import ObsBatch, Receiver, Sky
from sitl_sim.scenario import Scenario, load_orbit_file
from sitl_sim.trajectory import dcm_b2ned, euler_from_kinematics, truth_ecef
from sitl_sim.ugv import Ugv
from sitl_sim.uwb import UwbModel

CHUNK_S = 10.0


def make_sky(sc: Scenario, seed: int) -> Sky:
    """Truth orbit source (nominal -- GLONASS flown by its ICD model, :mod:`sitl_sim.orbits`
    --, or the scenario's RINEX file) and broadcast errors.

    A navigation file's clocks are taken with their group delay applied (``dt_sv - TGD``):
    the simulated L1-band signals are the ones an L1 C/A, E1 or B1I user corrects that way,
    as RTKLIB and every single-frequency receiver does."""
    systems = nominal_for(sc.constellation).systems
    if sc.nav_file:
        source = dataclasses.replace(load_orbit_file(sc.nav_file), apply_group_delay=True)
        ids = tuple(s for s in source.sat_ids if s[0] in systems)
    else:
        t0 = float(sc.t_start_gps_s)
        source = NominalSky(nominal_for(sc.constellation), t0, t0 + sc.duration_s,
                            GLONASS_NOMINAL_CHANNEL, stream(seed, "sat_clock"))  # fmt: skip
        ids = source.sat_ids
    g = sc.uav_gnss  # one sky: both receivers see the same broadcast errors
    err = OrbitErrorModel(ids, g.orbit_error_rac_m, stream(seed, "orbit"), g.sat_clock_error_m)
    return Sky(source, ids, err)


def _slip_seqs(slips, gnss_hz: float) -> list[tuple[int, str]]:
    return [(int(round(t * gnss_hz)) - 1, sat) for t, sat in slips]


class World:
    """The interactive world (module docstring).  ``seed`` defaults to the scenario's."""

    def __init__(self, scenario: Scenario, seed: int | None = None):
        sc = scenario
        self.scenario = sc
        self.seed = int(sc.seed if seed is None else seed)
        self.frame = sc.frame
        self.trajectory = sc.trajectory()
        self.mask = sc.mask
        self.ugv_mask = masks.preset("open-sky", el_min_rad=np.radians(sc.site.el_min_deg))
        self.buildings = sc.buildings
        self.imu_spec = sc.imu
        self.per = int(round(sc.imu_hz / sc.gnss_hz))
        self.dt_imu_s = 1.0 / sc.imu_hz
        self.dt_gnss_s = 1.0 / sc.gnss_hz
        self.uwb_every = int(round(sc.gnss_hz / sc.uwb_hz)) if sc.uwb_hz > 0 else 0
        self.t_start_gps_s = float(sc.t_start_gps_s)
        self.sky = make_sky(sc, self.seed)
        hum = float(sc.rel_humidity)
        self.receivers = {
            "uav": Receiver(
                "uav", self.sky, sc.uav_gnss, sc.clock, self.mask, self.dt_gnss_s, self.seed,
                hum, _slip_seqs(sc.slips, sc.gnss_hz), sc.dual_frequency,
            ),
            "ugv": Receiver(
                "ugv", self.sky, sc.ugv_gnss, sc.clock, self.ugv_mask, self.dt_gnss_s, self.seed,
                hum, _slip_seqs(sc.ugv_slips, sc.gnss_hz), sc.dual_frequency,
            ),
        }  # fmt: skip
        self.imu = ImuModel(sc.imu, self.dt_imu_s, self.seed)
        self.ahrs = AhrsModel(
            np.radians(sc.uav.ahrs_tilt_sigma_deg),
            np.radians(sc.uav.ahrs_heading_sigma_deg),
            self.seed,
        )
        obstacles = list(sc.ugv.geofence_enu_m or ())
        if sc.ugv.geofence_buildings:
            obstacles += [b.footprint_en_m for b in self.buildings]
        self.ugv = Ugv(sc.ugv, self.frame, obstacles)
        self.uwb = UwbModel(sc.uwb, self.buildings, self.seed)
        self.tick = 0
        self.n_ticks = int(round(sc.duration_s * sc.imu_hz))
        self._pending: list[UgvGoto | UgvHold] = []
        self._block: dict | None = None
        self._ugv_due: tuple | None = None  # (t, seq, UAV ENU) of the UGV's epoch to come

    # --- time ----------------------------------------------------------------------------
    def t_rel(self, tick) -> np.ndarray | float:
        return np.asarray(tick) / self.scenario.imu_hz

    @property
    def t_gps_s(self) -> float:
        return self.t_start_gps_s + float(self.t_rel(self.tick))

    @property
    def uav_truth(self) -> Truth:
        """The UAV's truth at the current time (receiver clock of the last epoch)."""
        tr = truth_ecef(self.trajectory, self.frame, np.array([float(self.t_rel(self.tick))]))
        clk = self.receivers["uav"].clock_state
        return Truth(
            self.t_gps_s, "uav", tr.pos_ecef_m[0], tr.vel_ecef_mps[0], tr.q_b2e_wxyz()[0],
            float(clk[0]), float(clk[1]),
        )  # fmt: skip

    # --- commands ------------------------------------------------------------------------
    def command(self, cmd: UgvGoto | UgvHold) -> None:
        """Queue a UGV command; it takes effect at the next GNSS epoch."""
        if not isinstance(cmd, UgvGoto | UgvHold):
            raise TypeError(f"not a UGV command: {cmd!r}")
        self._pending.append(cmd)

    def set_ugv_mode(self, mode: str, armed: bool) -> None:
        self.ugv.set_mode(mode, armed)

    # --- stepping ------------------------------------------------------------------------
    def step(self) -> list[Event]:
        """Advance one IMU tick; the events stamped at the new time (module docstring)."""
        out = self.step_uav()
        if self._ugv_due is not None:
            out.extend(self.step_ugv())
        return out

    def step_uav(self) -> list[Event]:
        """The first half of :meth:`step`: advance one tick, the UAV's events.  At a GNSS
        epoch the UGV's half (:meth:`step_ugv`: its commands applied, its move, its
        epoch, the range) is then due, and nothing of it has been computed: a lockstep
        simulator sends the UAV's epoch before it needs the companion's answer."""
        if self._ugv_due is not None:
            raise RuntimeError("step_ugv() is due before the next tick")
        if self._block is None or self.tick >= self._block["k1"]:
            k0 = self.tick
            k1 = max(k0 + 1, min(self.n_ticks, k0 + int(round(CHUNK_S * self.scenario.imu_hz))))
            k1 = max(k1, k0 + 1)
            self._block = uav_block(self, k0, k1)
        self.tick += 1
        b = self._block
        i = self.tick - b["k0"] - 1
        t = self.t_gps_s
        out: list[Event] = [
            ImuSample(t, self.dt_imu_s, b["imu"]["f_b_mps2"][i], b["imu"]["w_ib_b_rps"][i])
        ]
        if self.tick % self.per:
            return out
        e = self.tick // self.per - 1
        j = e - b["e0"]
        out.append(ds.truth_event(b["truth"], j, t, "uav"))
        out.append(ds.attitude_event(b["attitude"], j, t))
        out.append(ds.gnss_event(b["tab"]["gnss"], j, "uav"))
        out.append(ds.fix_event(b["tab"]["gnss"], b["tab"]["fix"], j, "uav"))
        self._ugv_due = (t, e, b["uav_enu"][j])
        return out

    def step_ugv(self) -> list[Event]:
        """The second half of an epoch's :meth:`step` (after :meth:`step_uav`)."""
        if self._ugv_due is None:
            raise RuntimeError("no GNSS epoch is due for the UGV")
        t, e, uav_enu = self._ugv_due
        self._ugv_due = None
        return self._ugv_epoch(t, e, uav_enu)

    def events(self, duration_s: float | None = None) -> Iterator[Event]:
        """Step until ``duration_s`` (the scenario's by default) has elapsed."""
        end = self.n_ticks if duration_s is None else int(round(duration_s * self.scenario.imu_hz))
        if end > self.n_ticks:
            self.n_ticks = end
        while self.tick < end:
            yield from self.step()

    def _ugv_epoch(self, t: float, seq: int, uav_enu: np.ndarray) -> list[Event]:
        for cmd in self._pending:
            self.ugv.apply(cmd)
        self._pending.clear()
        self.ugv.step(self.dt_gnss_s)  # on the estimate of the previous epoch
        rec = ugv_records(self, np.array([t]), np.array([seq]), self.ugv.pos_enu_m[None, :],
                          self.ugv.vel_enu_mps[None, :], np.array([self.ugv.heading_rad]),
                          [self.ugv.mode], [self.ugv.armed],
                          None if self.ugv.target_enu_m is None else self.ugv.target_enu_m[None, :],
                          uav_enu[None, :])  # fmt: skip
        out: list[Event] = [
            ds.truth_event(rec["truth"], 0, t, "ugv"),
            ds.gnss_event(rec["tab"]["gnss"], 0, "ugv"),
            ds.fix_event(rec["tab"]["gnss"], rec["tab"]["fix"], 0, "ugv"),
            ds.state_event(rec["state"], 0, t),
        ]
        if len(rec["uwb"]["t_gps_s"]):
            out.append(ds.uwb_event(rec["uwb"], 0))
        return out


def _q_from_heading(frame, heading_rad: np.ndarray) -> np.ndarray:
    eul = np.column_stack((np.zeros_like(heading_rad), np.zeros_like(heading_rad), heading_rad))
    C = np.einsum("ij,njk->nik", R_ned2ecef(frame.lat0_rad, frame.lon0_rad), dcm_b2ned(eul))
    q = Rotation.from_matrix(C).as_quat()
    q = np.column_stack((q[:, 3], q[:, :3]))
    return q * np.where(q[:, :1] < 0, -1.0, 1.0)


def _observe(w: World, name: str, t, pos, vel, seq) -> tuple[ObsBatch, dict]:
    rx = w.receivers[name]
    ob = rx.observe(t, pos, vel, seq)
    fx = spp_batch(
        ob.pseudorange_m, ob.sat_pos_ecef_m, ob.sat_clock_m, ob.doppler_hz,
        w.sky.wavelength_m, ob.sat_vel_ecef_mps, init_pos_ecef_m=w.frame.origin_ecef_m,
        sigma_code_m=rx.sigma_code_eff_m,
    )  # fmt: skip
    return ob, ds.obs_table(ob, w.sky.sat_ids, w.sky.wavelength_m, fx, w.sky.wavelength_f2_m)


def uav_block(w: World, k0: int, k1: int) -> dict:
    """IMU samples at ticks ``k0+1 .. k1`` and the UAV's GNSS epochs among them."""
    sc = w.scenario
    ticks = np.arange(k0 + 1, k1 + 1)
    t_rel = w.t_rel(ticks)
    ch = w.imu.chunk(w.trajectory, w.frame, t_rel)
    imu = {
        "t_gps_s": w.t_start_gps_s + t_rel,
        "f_b_mps2": ch.f_b_mps2,
        "w_ib_b_rps": ch.w_ib_b_rps,
        "f_true_mps2": ch.f_true_mps2,
        "w_true_rps": ch.w_true_rps,
        "accel_bias_mps2": ch.accel_bias_mps2,
        "gyro_bias_rps": ch.gyro_bias_rps,
    }
    ep_ticks = ticks[ticks % w.per == 0]
    seq = ep_ticks // w.per - 1
    t_ep = w.t_rel(ep_ticks)
    tr = truth_ecef(w.trajectory, w.frame, t_ep)
    ob, tab = _observe(w, "uav", w.t_start_gps_s + t_ep, tr.pos_ecef_m, tr.vel_ecef_mps, seq)
    truth = {
        "pos_ecef_m": tr.pos_ecef_m,
        "vel_ecef_mps": tr.vel_ecef_mps,
        "q_b2e_wxyz": tr.q_b2e_wxyz(),
        "clock_bias_m": ob.clock_m,
        "clock_drift_mps": ob.clock_drift_mps,
    }
    kin = w.trajectory.kinematics(t_ep)
    uav_enu = kin.pos_enu_m
    attitude = {"euler_rad": w.ahrs.report(euler_from_kinematics(kin)[0])}
    e0 = int(seq[0]) if len(seq) else int(k1 // w.per)
    del sc
    return {
        "k0": k0,
        "k1": k1,
        "imu": imu,
        "e0": e0,
        "truth": truth,
        "attitude": attitude,
        "tab": tab,
        "uav_enu": uav_enu,
    }


def ugv_records(
    w: World, t, seq, pos_enu, vel_enu, heading, modes, armed, target_enu, uav_enu
) -> dict:
    """The UGV's truth, GNSS, fix, state and the UWB ranges for E epochs (vectorised)."""
    t_gps = np.asarray(t, dtype=float)
    seq = np.asarray(seq, dtype=int)
    E = len(t_gps)
    pos = w.frame.enu2ecef(pos_enu)
    vel = w.frame.vec_enu2ecef(vel_enu)
    ob, tab = _observe(w, "ugv", t_gps, pos, vel, seq)
    truth = {
        "pos_ecef_m": pos,
        "vel_ecef_mps": vel,
        "q_b2e_wxyz": _q_from_heading(w.frame, np.asarray(heading, dtype=float)),
        "clock_bias_m": ob.clock_m,
        "clock_drift_mps": ob.clock_drift_mps,
    }
    # the UGV's own navigation solution (sitl_sim.ugv.UgvNav): what it reports everywhere
    est, vest, hacc, vacc = w.ugv.nav.update(w.dt_gnss_s, pos, vel, tab["fix"])
    tgt = np.full((E, 3), np.nan) if target_enu is None else w.frame.enu2ecef(target_enu)
    state = {
        "pos_ecef_m": est,
        "vel_ecef_mps": vest,
        "mode": np.asarray(modes, dtype="<U8"),
        "armed": np.asarray(armed, dtype=bool),
        "target_pos_ecef_m": np.broadcast_to(tgt, (E, 3)).copy(),
    }
    # UWB at its epochs; the radio draws its numbers at every UWB epoch, in range or not
    if w.uwb_every:
        sel = (seq + 1) % w.uwb_every == 0
    else:
        sel = np.zeros(E, dtype=bool)
    ub = w.uwb.measure(np.asarray(uav_enu)[sel], np.asarray(pos_enu)[sel])
    keep = ub.valid & np.all(np.isfinite(est[sel]), axis=1)
    idx = np.flatnonzero(sel)[keep]
    uwb = {
        "t_gps_s": t_gps[idx],
        "seq": seq[idx].astype(np.int64),
        "range_m": ub.range_m[keep],
        "range_sigma_m": np.full(len(idx), w.scenario.uwb.filter_sigma_m),
        "anchor_pos_ecef_m": est[idx],
        "anchor_hacc_m": hacc[idx],
        "anchor_vacc_m": vacc[idx],
        "anchor_id": np.full(len(idx), 2, dtype=np.int64),
        "rx_power_dbm": ub.rx_power_dbm[keep],
        "fp_power_dbm": ub.fp_power_dbm[keep],
        "los": ub.los[keep].astype(np.int8),  # the simulator's truth record, never reported
        "range_true_m": ub.range_true_m[keep],
        "bias_m": ub.bias_m[keep],
        "noise_m": ub.noise_m[keep],
        "outlier_m": ub.outlier_m[keep],
    }
    return {"truth": truth, "tab": tab, "state": state, "uwb": uwb}


def generate(
    scenario: Scenario, seed: int | None = None, duration_s: float | None = None
) -> ds.Dataset:
    """The whole run, vectorised, without commands (the UGV holds its start), as a data set.

    Gives the same events as :class:`World` for the same scenario and seed."""
    w = World(scenario, seed)
    dur = scenario.duration_s if duration_s is None else float(duration_s)
    n = int(round(dur * scenario.imu_hz))
    w.n_ticks = n
    blk = uav_block(w, 0, n)
    E = len(blk["truth"]["pos_ecef_m"])
    t_ep = blk["imu"]["t_gps_s"][w.per - 1 :: w.per][:E]
    seq = np.arange(E)
    u = w.ugv
    rep = lambda a: np.repeat(np.asarray(a, dtype=float)[None, :], E, axis=0)  # noqa: E731
    ugv = ugv_records(w, t_ep, seq, rep(u.pos_enu_m), np.zeros((E, 3)), np.full(E, u.heading_rad),
                      [u.mode] * E, [u.armed] * E,
                      None if u.target_enu_m is None else rep(u.target_enu_m), blk["uav_enu"])  # fmt: skip
    arrays: dict[str, np.ndarray] = {
        "meta.scenario_json": np.array(json.dumps(scenario.to_dict(), sort_keys=True)),
        "meta.seed": np.array(w.seed),
        "meta.version": np.array(ds.VERSION),
        "imu.dt_s": np.array(w.dt_imu_s),
    }
    for k, v in blk["imu"].items():
        arrays[f"imu.{k}"] = v
    dense = truth_ecef(w.trajectory, w.frame, w.t_rel(np.arange(1, n + 1)))
    arrays["truth_dense.uav.pos_ecef_m"] = dense.pos_ecef_m
    arrays["truth_dense.uav.vel_ecef_mps"] = dense.vel_ecef_mps
    arrays["truth_dense.uav.q_b2e_wxyz"] = dense.q_b2e_wxyz()
    for name, tab, truth in (("uav", blk["tab"], blk["truth"]), ("ugv", ugv["tab"], ugv["truth"])):
        for k, v in tab["gnss"].items():
            arrays[f"gnss.{name}.{k}"] = v
        for k, v in tab["fix"].items():
            arrays[f"fix.{name}.{k}"] = v
        for k, v in truth.items():
            arrays[f"truth.{name}.{k}"] = v
    for k, v in blk["attitude"].items():
        arrays[f"attitude.uav.{k}"] = v
    for k, v in ugv["state"].items():
        arrays[f"ugv_state.{k}"] = v
    for k, v in ugv["uwb"].items():
        arrays[f"uwb.{k}"] = v
    return ds.Dataset(arrays)
