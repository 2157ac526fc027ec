"""Simulated GNSS receivers: observables per satellite and epoch, vectorised over both.

Everything is computed on ``(E, S)`` arrays -- E epochs by all S satellites of the
constellation -- with a visibility mask, so that one epoch at a time (the interactive
world) and a whole run at once (the fast generator) run the same code on the same shapes
and draw the same random numbers.

Per satellite ``s`` and epoch (``GnssEpoch``'s model, ``r`` including the Sagnac term)::

    P   = r + c dt_rx - c dt_sv + T + I + mp_P + n_P
    Phi = r + c dt_rx - c dt_sv + T - I + N lambda + mp_Phi + n_Phi        (metres; /lambda)
    D   = -(rho_dot + c ddt_rx - c ddt_sv) / lambda + n_D                          (Hz)
    rho_dot = (u . R3(w tau) v_sv - u . v_rx) / (1 + u . R3(w tau) v_sv / c)

(``rho_dot`` is the exact rate of ``r`` in receiver time: the transmit time moves by
``1 - dtau/dt``; the Sagnac rotation's own rate, < 1e-5 m/s, is neglected).

* ``r = |R3(OMEGA_E tau) p_sv(t - tau) - p_rx(t)|`` from the *true* orbits, ``tau`` solved by
  a fixed number of light-time iterations (fixed so that results do not depend on the
  batch); ``p_rx`` the true antenna position at true reception time ``t``.
* receiver clock ``c dt_rx``: two-state random walk (:class:`~sitl_sim.errors.ClockModel`).
  One clock for all systems: *no inter-system biases* are simulated (the filter has one
  clock state).  True satellite clocks are the orbit source's (zero for nominal orbits);
  the reported (broadcast) ``sat_clock_m`` adds the broadcast clock error of
  :class:`~sitl_sim.errors.OrbitErrorModel`.
* ``T``: Saastamoinen zenith delay at the receiver's true height with the scenario's
  humidity, times the Black & Eisner mapping (:mod:`coopnav_mav.core.atmosphere`).
* ``I``: Klobuchar L1 delay scaled by ``(f_L1/f)^2``; off unless ``GnssNoiseSpec.iono``.
* ``mp_P``, ``mp_Phi``: a unit first-order Gauss-Markov process per satellite (tau of the
  spec; phase uses the same tau) times the spec's zero-elevation sigma times the elevation
  model (``cos(el)`` by default, :func:`~coopnav_mav.core.sensor_specs.multipath_scale`);
  the state persists while the satellite is tracked and restarts from the stationary
  distribution when it is (re)acquired.
* ``N``: an integer ambiguity drawn at acquisition, kept until the satellite is lost or a
  cycle slip is injected (which adds a nonzero integer).  ``lock`` is False whenever ``N``
  may differ from the previous epoch's (new, reacquired or slipped); ``slip`` is True only
  for an injected slip.
* white noise ``n_P``, ``n_Phi``, ``n_D`` with the spec's sigmas.
* reported satellite positions/velocities are the *broadcast* ones: truth plus the orbit
  error of :class:`~sitl_sim.errors.OrbitErrorModel`; the observables use the truth.
* ``C/N0 = 35 + 15 sin(el) - 6 min(|mp_P| / 10 m, 1)`` dB-Hz: strong overhead, weaker low
  and under strong multipath.  Deterministic, documented, nothing more.

Carriers: GPS L1 and Galileo E1 1575.42 MHz, BeiDou B1I 1561.098 MHz, GLONASS L1 FDMA
``1602 + 0.5625 k`` MHz with the nominal channel ``k`` of each slot.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from coopnav_mav.core import atmosphere
from coopnav_mav.core.frames import ecef2lla
from coopnav_mav.core.masks import Mask
from coopnav_mav.core.orbits import (
    C_MPS,
    GLONASS_NOMINAL_CHANNEL,
    OMEGA_E_WGS84_RPS,
    OrbitSource,
    sagnac_rotate,
    transmit_states,
)
from coopnav_mav.core.sensor_specs import ClockSpec, GnssNoiseSpec, multipath_scale
from coopnav_mav.core.spp import enu_rotations
from sitl_sim.errors import (
    GNSS_SUB,
    RECEIVER_INDEX,
    ClockModel,
    GaussMarkov,
    OrbitErrorModel,
    stream,
)

F_L1_HZ = 1575.42e6
F_B1I_HZ = 1561.098e6
F_GLO_L1_HZ = 1602.0e6
DF_GLO_L1_HZ = 0.5625e6
N_LIGHT_TIME_ITER = 3  # from a 20 ms guess: 6e-8 s, 2e-13 s, 5e-19 s after steps 1-3
AMBIGUITY_SPAN = 2**20  # integer ambiguities drawn uniformly in [-2^20, 2^20)


def carrier_freq_hz(
    sat_ids: Sequence[str], glonass_channel: dict[str, int] | None = None
) -> np.ndarray:
    """L1-band carrier frequency of each satellite (see module docstring); GLONASS channels
    from ``glonass_channel`` (a navigation file's) or the nominal slot assignment."""
    chan = {**GLONASS_NOMINAL_CHANNEL, **(glonass_channel or {})}
    out = np.empty(len(sat_ids))
    for i, s in enumerate(sat_ids):  # setup only (once per constellation), not a hot path
        if s[0] == "R":
            out[i] = F_GLO_L1_HZ + DF_GLO_L1_HZ * chan.get(s, 0)
        elif s[0] == "C":
            out[i] = F_B1I_HZ
        else:
            out[i] = F_L1_HZ
    return out


@dataclass(frozen=True, slots=True, eq=False)
class SkyBatch:
    """True satellite states at the transmit times of signals received at (E,) epochs."""

    pos_tx_ecef_m: np.ndarray  # (E, S, 3) truth, ECEF frame of transmit
    vel_tx_ecef_mps: np.ndarray
    clk_s: np.ndarray  # (E, S)
    clk_drift_sps: np.ndarray
    valid: np.ndarray  # (E, S)
    tau_s: np.ndarray  # (E, S)
    pos_rot_ecef_m: np.ndarray  # (E, S, 3) truth rotated into the ECEF frame of reception
    vel_rot_ecef_mps: np.ndarray
    orbit_err_m: np.ndarray  # (E, S, 3) broadcast minus truth, ECEF
    orbit_err_mps: np.ndarray
    clock_err_m: np.ndarray  # (E, S) broadcast minus true satellite clock, c dt (m)


class Sky:
    """The satellites both receivers see: the true orbit source and the broadcast error."""

    def __init__(self, source: OrbitSource, sat_ids: Sequence[str], orbit_err: OrbitErrorModel):
        self.source = source
        self.sat_ids = tuple(sat_ids)
        self.orbit_err = orbit_err
        self._orbit_idx = np.array([orbit_err.index[s] for s in self.sat_ids])
        self.freq_hz = carrier_freq_hz(self.sat_ids, getattr(source, "glonass_channel", None))
        self.wavelength_m = C_MPS / self.freq_hz

    def _states_at(self, t: np.ndarray):
        """States of every satellite at per-(epoch, satellite) times ``t`` (E, S)."""
        E, S = t.shape
        states_at = getattr(self.source, "states_at", None)
        ids = self.sat_ids * E
        if callable(states_at):
            st = states_at(t.ravel(), ids)
            pos, vel = st.pos_ecef_m.reshape(E, S, 3), st.vel_ecef_mps.reshape(E, S, 3)
            return (
                pos,
                vel,
                st.clk_bias_s.reshape(E, S),
                st.clk_drift_sps.reshape(E, S),
                st.valid.reshape(E, S),
            )
        raise TypeError("orbit source without states_at")

    def transmit(self, t_rx_gps_s: np.ndarray, rx_pos_ecef_m: np.ndarray) -> SkyBatch:
        t_r = np.asarray(t_rx_gps_s, dtype=float)
        rx = np.asarray(rx_pos_ecef_m, dtype=float).reshape(-1, 3)
        E, S = len(t_r), len(self.sat_ids)
        if not callable(getattr(self.source, "states_at", None)):
            return self._transmit_generic(t_r, rx)
        tau = np.full((E, S), 0.075)
        for _ in range(N_LIGHT_TIME_ITER):
            pos, *_ = self._states_at(t_r[:, None] - tau)
            d = sagnac_rotate(pos, tau) - rx[:, None, :]
            tau = np.where(np.isfinite(d[..., 0]), np.sqrt(np.sum(d * d, axis=-1)) / C_MPS, 0.075)
        t_tx = t_r[:, None] - tau
        pos, vel, clk, drift, valid = self._states_at(t_tx)
        return self._finish(t_tx, tau, pos, vel, clk, drift, valid)

    def _transmit_generic(self, t_r: np.ndarray, rx: np.ndarray) -> SkyBatch:
        """Per-epoch light time through ``orbits.transmit_states`` for sources without a
        vectorised ``states_at`` (a loop over epochs, not over satellites)."""
        outs = [transmit_states(self.source, rx[e], t_r[e], self.sat_ids) for e in range(len(t_r))]
        tau = np.stack([np.where(np.isfinite(o[1]), o[1], 0.075) for o in outs])
        g = lambda name: np.stack([getattr(o[0], name) for o in outs])  # noqa: E731
        return self._finish(
            t_r[:, None] - tau, tau, g("pos_ecef_m"), g("vel_ecef_mps"), g("clk_bias_s"),
            g("clk_drift_sps"), g("valid"),
        )  # fmt: skip

    def _finish(self, t_tx, tau, pos, vel, clk, drift, valid) -> SkyBatch:
        idx = np.broadcast_to(self._orbit_idx, tau.shape)
        # keep the RAC frame finite on NaN rows (any two non-parallel vectors)
        p0 = np.where(valid[..., None], pos, np.array([1.0, 0.0, 0.0]))
        v0 = np.where(valid[..., None], vel, np.array([0.0, 1.0, 0.0]))
        de, dv = self.orbit_err.ecef(t_tx, idx, p0, v0)
        return SkyBatch(
            pos, vel, clk, drift, valid, tau,
            sagnac_rotate(pos, tau, OMEGA_E_WGS84_RPS), sagnac_rotate(vel, tau, OMEGA_E_WGS84_RPS),
            de, dv, self.orbit_err.clock(t_tx, idx),
        )  # fmt: skip


@dataclass(frozen=True, slots=True, eq=False)
class ObsBatch:
    """One receiver's observations over E epochs for all S satellites; rows where
    ``visible`` is False carry no observation.  Error terms are kept per term so that
    ``pseudorange_m - range_m == clock_m - (sat_clock_m - sat_clock_err_m) + tropo_m +
    iono_m + mp_code_m + noise_code_m`` holds exactly (to rounding)."""

    t_gps_s: np.ndarray  # (E,)
    seq: np.ndarray  # (E,)
    visible: np.ndarray  # (E, S)
    pseudorange_m: np.ndarray
    carrier_cycles: np.ndarray
    doppler_hz: np.ndarray
    cn0_dbhz: np.ndarray
    lock: np.ndarray
    slip: np.ndarray
    sat_pos_ecef_m: np.ndarray  # (E, S, 3) broadcast
    sat_vel_ecef_mps: np.ndarray
    sat_clock_m: np.ndarray  # broadcast: true + sat_clock_err_m
    # truth and per-term errors
    range_m: np.ndarray
    clock_m: np.ndarray  # (E,) receiver clock bias, m
    clock_drift_mps: np.ndarray  # (E,)
    tropo_m: np.ndarray
    iono_m: np.ndarray
    mp_code_m: np.ndarray
    noise_code_m: np.ndarray
    mp_phase_m: np.ndarray
    noise_phase_m: np.ndarray
    noise_doppler_hz: np.ndarray
    ambiguity_cycles: np.ndarray
    orbit_err_m: np.ndarray  # (E, S, 3)
    sat_clock_err_m: np.ndarray  # (E, S) broadcast minus true satellite clock (m)
    az_rad: np.ndarray
    el_rad: np.ndarray


class Receiver:
    """One simulated receiver (``"uav"`` or ``"ugv"``) with its own clock, tracking state and
    random streams.  :meth:`observe` must be called with consecutive epochs."""

    def __init__(
        self,
        name: str,
        sky: Sky,
        spec: GnssNoiseSpec,
        clock: ClockSpec,
        mask: Mask,
        dt_s: float,
        seed: int,
        rel_humidity: float = atmosphere.STD_REL_HUMIDITY,
        slips: Sequence[tuple[int, str]] = (),
    ):
        self.name = name
        self.sky = sky
        self.spec = spec
        self.mask = mask
        self.dt_s = float(dt_s)
        self.rel_humidity = float(rel_humidity)
        ri = RECEIVER_INDEX[name]
        self._rng = {k: stream(seed, "gnss", ri, v) for k, v in GNSS_SUB.items()}
        S = len(sky.sat_ids)
        self._tracked = np.zeros(S, dtype=bool)
        self._amb = np.zeros(S)
        self._mp_c = np.zeros(S)
        self._mp_p = np.zeros(S)
        # unit processes, scaled by the elevation model's sigma at each epoch
        self._gm_c = GaussMarkov(1.0, spec.mp_tau_s, dt_s)
        self._gm_p = GaussMarkov(1.0, spec.mp_tau_s, dt_s)
        self._clock = ClockModel(clock.q_bias_m2ps, clock.q_drift_m2ps3, dt_s)
        z = stream(seed, "clock", ri, 0).standard_normal(2)
        self._clk_state = np.array(
            [clock.init_bias_sigma_m * z[0], clock.init_drift_sigma_mps * z[1]]
        )
        self._clk_rng = stream(seed, "clock", ri, 1)
        index = {s: i for i, s in enumerate(sky.sat_ids)}
        self._slips: dict[int, list[int]] = {}
        for seq, sat in slips:
            if sat in index:
                self._slips.setdefault(int(seq), []).append(index[sat])
        # an effective code sigma for the standalone fix's accuracy (hacc = sigma * HDOP)
        self.sigma_code_eff_m = spec.ure_m

    @property
    def clock_state(self) -> np.ndarray:
        """Current (bias_m, drift_mps) of the receiver clock."""
        return self._clk_state.copy()

    def observe(self, t_gps_s, rx_pos_ecef_m, rx_vel_ecef_mps, seq) -> ObsBatch:
        t = np.atleast_1d(np.asarray(t_gps_s, dtype=float))
        rx = np.asarray(rx_pos_ecef_m, dtype=float).reshape(-1, 3)
        vrx = np.asarray(rx_vel_ecef_mps, dtype=float).reshape(-1, 3)
        seq = np.atleast_1d(np.asarray(seq, dtype=int))
        E, S = len(t), len(self.sky.sat_ids)
        sky = self.sky.transmit(t, rx)
        # geometry in the frame of reception
        d = sky.pos_rot_ecef_m - rx[:, None, :]
        rng_m = np.sqrt(np.sum(d * d, axis=-1))
        u = d / np.where(np.isfinite(rng_m), rng_m, 1.0)[..., None]
        lat, lon, h = ecef2lla(rx)
        lat, lon, h = np.atleast_1d(lat), np.atleast_1d(lon), np.atleast_1d(h)
        u_enu = np.einsum("esk,ekj->esj", u, enu_rotations(lat, lon))
        az = np.mod(np.arctan2(u_enu[..., 0], u_enu[..., 1]), 2 * np.pi)
        el = np.arcsin(np.clip(u_enu[..., 2], -1.0, 1.0))
        visible = sky.valid & self.mask.visible(
            np.where(sky.valid, az, 0.0), np.where(sky.valid, el, -1.0)
        )
        # random numbers: one (S,) block per stream and epoch, whatever is visible
        r = self._rng
        w = {
            k: r[k].standard_normal((E, S))
            for k in ("code", "phase", "doppler", "mp_code", "mp_phase")
        }
        u_amb = r["ambiguity"].random((E, S))
        u_slip = r["slip"].random((E, S))
        # tracking: ambiguities and multipath states run epoch by epoch (vectorised over S)
        amb = np.empty((E, S))
        mpc = np.empty((E, S))
        mpp = np.empty((E, S))
        lock = np.empty((E, S), dtype=bool)
        slip = np.zeros((E, S), dtype=bool)
        for e in range(E):
            vis = visible[e]
            new = vis & ~self._tracked
            inj = np.zeros(S, dtype=bool)
            inj[self._slips.get(int(seq[e]), [])] = True
            sl = vis & self._tracked & inj
            a = np.where(new, np.floor(u_amb[e] * 2 * AMBIGUITY_SPAN) - AMBIGUITY_SPAN, self._amb)
            k = np.floor(u_slip[e] * 100.0) - 50.0
            a = np.where(sl, a + np.where(k >= 0, k + 1.0, k), a)
            self._mp_c = self._gm_c.step(self._mp_c, w["mp_code"][e], restart=new)
            self._mp_p = self._gm_p.step(self._mp_p, w["mp_phase"][e], restart=new)
            self._amb = np.where(vis, a, 0.0)
            self._mp_c = np.where(vis, self._mp_c, 0.0)
            self._mp_p = np.where(vis, self._mp_p, 0.0)
            self._tracked = vis.copy()
            amb[e], mpc[e], mpp[e] = self._amb, self._mp_c, self._mp_p
            lock[e] = vis & ~new & ~sl
            slip[e] = sl
        clk = self._clock.sequence(self._clk_state, self._clk_rng.standard_normal((E, 2)))
        self._clk_state = clk[-1].copy()
        clk_m, drift_mps = clk[:, 0], clk[:, 1]
        spec = self.spec
        lam = self.sky.wavelength_m
        tropo = np.zeros((E, S))
        if spec.tropo:
            tropo = atmosphere.tropo_slant_m(lat[:, None], h[:, None], el, self.rel_humidity)
        iono = np.zeros((E, S))
        if spec.iono:
            iono = atmosphere.klobuchar_m(lat[:, None], lon[:, None], az, el, t[:, None])
            iono = iono * (F_L1_HZ / self.sky.freq_hz) ** 2
        sat_clk_m = C_MPS * sky.clk_s
        mp_scale = multipath_scale(spec.mp_el_model, el)
        mpc = mpc * (spec.mp_sigma_m * mp_scale)
        mpp = mpp * (spec.mp_phase_sigma_m * mp_scale)
        n_code = spec.code_sigma_m * w["code"]
        n_phase = spec.phase_sigma_m * w["phase"]
        n_dopp = spec.doppler_sigma_hz * w["doppler"]
        common = clk_m[:, None] - sat_clk_m + tropo
        pr = rng_m + common + iono + mpc + n_code
        phase_m = rng_m + common - iono + amb * lam + mpp + n_phase
        # range rate at reception: d/dt |R3 p_sv(t - tau) - p_rx(t)| with dtau/dt = rate / c
        a_sv = np.sum(u * sky.vel_rot_ecef_mps, axis=-1)
        rate = (a_sv - np.sum(u * vrx[:, None, :], axis=-1)) / (1.0 + a_sv / C_MPS)
        dopp = -(rate + drift_mps[:, None] - C_MPS * sky.clk_drift_sps) / lam + n_dopp
        cn0 = 35.0 + 15.0 * np.sin(el) - 6.0 * np.minimum(np.abs(mpc) / 10.0, 1.0)
        vis3 = visible[..., None]
        return ObsBatch(
            t_gps_s=t,
            seq=seq,
            visible=visible,
            pseudorange_m=np.where(visible, pr, np.nan),
            carrier_cycles=np.where(visible, phase_m / lam, np.nan),
            doppler_hz=np.where(visible, dopp, np.nan),
            cn0_dbhz=np.where(visible, cn0, np.nan),
            lock=lock,
            slip=slip,
            sat_pos_ecef_m=np.where(vis3, sky.pos_tx_ecef_m + sky.orbit_err_m, np.nan),
            sat_vel_ecef_mps=np.where(vis3, sky.vel_tx_ecef_mps + sky.orbit_err_mps, np.nan),
            sat_clock_m=np.where(visible, sat_clk_m + sky.clock_err_m, np.nan),
            range_m=rng_m,
            clock_m=clk_m,
            clock_drift_mps=drift_mps,
            tropo_m=tropo,
            iono_m=iono,
            mp_code_m=mpc,
            noise_code_m=n_code,
            mp_phase_m=mpp,
            noise_phase_m=n_phase,
            noise_doppler_hz=n_dopp,
            ambiguity_cycles=amb,
            orbit_err_m=sky.orbit_err_m,
            sat_clock_err_m=sky.clock_err_m,
            az_rad=az,
            el_rad=el,
        )
