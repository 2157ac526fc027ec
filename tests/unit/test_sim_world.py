"""The world: determinism, World == Dataset, event order, UGV commands and navigation solution,
UWB, Fig. 2 PDOP."""

from dataclasses import replace

import numpy as np
import pytest

from coopnav_mav.core import dop, frames, ins
from coopnav_mav.core.types import (
    AttitudeReport,
    GnssEpoch,
    ImuSample,
    StandaloneFix,
    Truth,
    UgvGoto,
    UgvHold,
    UwbRange,
    VehicleState,
)
from sitl_sim.dataset import Dataset, DatasetError, load_npz
from sitl_sim.errors import AhrsModel
from sitl_sim.scenario import load_scenario
from sitl_sim.world import World, generate, make_sky

ORDER = [
    Truth, AttitudeReport, GnssEpoch, StandaloneFix,  # the UAV
    Truth, GnssEpoch, StandaloneFix, VehicleState,  # the UGV
    UwbRange,
]  # fmt: skip
PER_EPOCH = len(ORDER)  # events of a GNSS epoch with a UWB range (9)


def _same(a, b, tol=1e-9):
    assert type(a) is type(b)
    for f in a.__slots__:
        x, y = getattr(a, f), getattr(b, f)
        if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            np.testing.assert_allclose(x, y, rtol=0, atol=tol, equal_nan=True, err_msg=f)
        elif isinstance(x, float):
            assert x == pytest.approx(y, abs=tol, nan_ok=True), f
        else:
            assert x == y, f


def test_event_order_and_rates():
    sc = load_scenario("building", seed=1, gnss_hz=2.0, uwb_hz=1.0)
    w = World(sc)
    first = w.step()
    assert len(first) == 1 and isinstance(first[0], ImuSample)
    assert first[0].t_gps_s == pytest.approx(sc.t_start_gps_s + 0.01, abs=1e-6)
    evs = []
    while w.tick < 50:
        evs = w.step()
    assert [type(e) for e in evs] == [ImuSample] + ORDER[:-1]  # epoch 0 at 0.5 s: no UWB
    while w.tick < 100:
        evs = w.step()
    assert [type(e) for e in evs] == [ImuSample] + ORDER
    assert evs[1].vehicle == "uav" and evs[2].vehicle == "uav"
    assert evs[3].vehicle == "uav" and evs[6].vehicle == "ugv" and evs[3].epoch_seq == 1
    assert all(e.t_gps_s == pytest.approx(sc.t_start_gps_s + 1.0, abs=1e-6) for e in evs)


def test_world_equals_dataset_and_seeds_behave():
    sc = load_scenario("urban-canyon", seed=3)
    a = list(World(sc).events(12.0))
    b = list(generate(sc, 3, 12.0).events())
    assert len(a) == len(b) == 1200 + 12 * PER_EPOCH
    for x, y in zip(a, b, strict=True):
        _same(x, y)
    c = list(World(sc).events(12.0))
    for x, y in zip(a, c, strict=True):
        _same(x, y, tol=0.0)
    d = list(World(sc, seed=4).events(2.0))
    assert not np.allclose(a[0].f_b_mps2, d[0].f_b_mps2)
    assert not np.allclose(a[102].pseudorange_m[:2], d[102].pseudorange_m[:2])
    assert isinstance(a[101], AttitudeReport) and a[101].roll_rad != d[101].roll_rad


def test_npz_round_trip(tmp_path):
    sc = load_scenario("open-sky", seed=2, constellation="gnss")
    d = generate(sc, 2, 5.0)
    p = tmp_path / "run.npz"
    d.save_npz(p)
    e = load_npz(p)
    assert e.scenario == sc and e.seed == 2
    assert set(e.keys()) == set(d.keys())
    for k in d.keys():
        np.testing.assert_array_equal(e[k], d[k])
    for x, y in zip(d.events(), e.events(), strict=True):
        _same(x, y, tol=0.0)
    assert e["imu.t_gps_s"].shape == (500,) and e["gnss.uav.t_gps_s"].shape == (5,)
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(DatasetError):
        load_npz(tmp_path / "bad.npz")
    with pytest.raises(DatasetError):
        load_npz(tmp_path / "missing.npz")
    with pytest.raises(DatasetError):
        Dataset({"imu.t_gps_s": np.zeros(1)})


def test_saved_data_set_replays_the_worlds_events(tmp_path):
    """generate -> save_npz -> load_npz -> events() is World.events(), AttitudeReports
    included (one per GNSS epoch, right after the UAV's Truth)."""
    sc = load_scenario("building", seed=5)
    p = tmp_path / "run.npz"
    generate(sc, 5, 8.0).save_npz(p)
    d = load_npz(p)
    assert int(d["meta.version"]) == 2 and d["attitude.uav.euler_rad"].shape == (8, 3)
    a = list(World(sc).events(8.0))
    b = list(d.events())
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        _same(x, y)
    att = [i for i, e in enumerate(b) if isinstance(e, AttitudeReport)]
    assert len(att) == 8
    assert all(isinstance(b[i - 1], Truth) and b[i - 1].vehicle == "uav" for i in att)


def _euler_errors(sc, evs) -> np.ndarray:
    """Reported minus true roll/pitch/yaw (NED at the origin, as the truth is) per epoch."""
    out, truth = [], None
    for e in evs:
        if isinstance(e, Truth) and e.vehicle == "uav":
            truth = e
        elif isinstance(e, AttitudeReport):
            assert e.vehicle == "uav" and e.t_gps_s == truth.t_gps_s
            true = ins.euler_from_q_b2e(truth.q_b2e_wxyz, sc.frame.lat0_rad, sc.frame.lon0_rad)
            d = np.array([e.roll_rad, e.pitch_rad, e.yaw_rad]) - np.array(true)
            d[2] = (d[2] + np.pi) % (2 * np.pi) - np.pi
            out.append(d)
    return np.array(out)


def test_attitude_reports_are_truth_plus_the_ahrs_error():
    """Each run's reports are the truth plus the AhrsModel's errors for its seed (a per-run
    constant and a tenth-size jitter), on every trajectory; yaw stays in [-pi, pi)."""
    for name, seed in (("urban-canyon", 1), ("building", 2), ("open-sky", 3)):
        sc = load_scenario(name, seed=seed)
        evs = list(World(sc).events(30.0))
        err = _euler_errors(sc, evs)
        u = sc.uav
        ahrs = AhrsModel(np.radians(u.ahrs_tilt_sigma_deg), np.radians(u.ahrs_heading_sigma_deg),
                         seed)  # fmt: skip
        np.testing.assert_allclose(err, ahrs.errors(30), rtol=0, atol=1e-9)
        yaw = np.array([e.yaw_rad for e in evs if isinstance(e, AttitudeReport)])
        assert np.all((yaw >= -np.pi) & (yaw < np.pi))
        # the constant dominates: the reports scatter by a tenth of it about their mean
        np.testing.assert_allclose(np.mean(err, axis=0), ahrs.bias_rad, rtol=0,
                                   atol=4 * 0.1 * np.radians(u.ahrs_heading_sigma_deg) / np.sqrt(30))  # fmt: skip


def test_attitude_reports_are_within_their_stated_sigmas():
    """What the report claims (AttitudeReport.tilt_sigma_rad/heading_sigma_rad, the same over
    MAVLink, which carries no accuracy) bounds the scenario's AHRS error: over 2000 runs the
    RMS error per axis is below the stated 1-sigma and 99.9 % of reports lie within 3 of
    them.  The default AHRS (0.5 deg tilt, 2 deg heading) errs by a quarter and 0.4 of what
    the report states."""
    u = load_scenario("urban-canyon", seed=0).uav
    tilt, heading = np.radians(u.ahrs_tilt_sigma_deg), np.radians(u.ahrs_heading_sigma_deg)
    err = np.array([AhrsModel(tilt, heading, s).errors(1)[0] for s in range(2000)])
    rep = AttitudeReport(0.0, "uav", 0.0, 0.0, 0.0)
    stated = np.array([rep.tilt_sigma_rad, rep.tilt_sigma_rad, rep.heading_sigma_rad])
    rms = np.sqrt(np.mean(err**2, axis=0))
    assert np.all(rms < stated)
    np.testing.assert_allclose(rms / stated, [0.25, 0.25, 0.40], rtol=0.06, atol=0)
    assert np.mean(np.all(np.abs(err) < 3 * stated, axis=1)) >= 0.999
    # and the reports in a run carry those stated sigmas
    a = next(e for e in World(load_scenario("open-sky", seed=0)).events(1.0)
             if isinstance(e, AttitudeReport))  # fmt: skip
    assert (a.tilt_sigma_rad, a.heading_sigma_rad) == (rep.tilt_sigma_rad, rep.heading_sigma_rad)


def test_ugv_guided_commands_step_limit_and_target_persistence():
    sc = load_scenario("open-sky", seed=5, ugv__start_enu_m=[100.0, 0.0])
    w = World(sc)
    fr = w.frame
    states = []

    def run_epochs(n, cmd=None):
        for _ in range(n):
            if cmd is not None:
                w.command(cmd(w.t_gps_s))
            for _ in range(w.per):
                for ev in w.step():
                    if isinstance(ev, Truth) and ev.vehicle == "ugv":
                        states.append(fr.ecef2enu(ev.pos_ecef_m))

    tgt = fr.enu2ecef(np.array([100.0, 20.0, 0.0]))
    run_epochs(1)
    w.command(UgvGoto(w.t_gps_s, tgt))
    run_epochs(1)  # applied at this epoch: moves 1 m
    assert np.linalg.norm(states[-1][:2] - states[-2][:2]) == pytest.approx(1.0, abs=1e-9)
    run_epochs(5, cmd=lambda t: UgvGoto(t, tgt))
    steps = np.linalg.norm(np.diff(np.array(states)[:, :2], axis=0), axis=1)
    assert np.all(steps <= 1.0 + 1e-9)
    y_before = states[-1][1]
    run_epochs(6)  # commands stop: the target stays (no command timeout), 1 m an epoch
    assert w.ugv.target_enu_m is not None
    assert states[-1][1] - y_before == pytest.approx(6.0, abs=0.05)
    # HOLD rejects goto (and cleared the target); a hold command clears the target
    w.set_ugv_mode("HOLD", True)
    w.command(UgvGoto(w.t_gps_s, tgt))
    run_epochs(2)
    assert w.ugv.rejected == 1 and states[-1][1] == states[-3][1]
    w.set_ugv_mode("GUIDED", True)
    run_epochs(1)
    assert w.ugv.target_enu_m is None and states[-1][1] == states[-2][1]
    w.command(UgvGoto(w.t_gps_s, tgt))
    w.command(UgvHold(w.t_gps_s))
    run_epochs(1)
    assert w.ugv.target_enu_m is None
    with pytest.raises(TypeError):
        w.command("go")


def test_ugv_arrives_in_its_own_frame_and_holds_and_state_reports_target():
    sc = load_scenario("open-sky", seed=6, ugv__start_enu_m=[80.0, 0.0])
    w = World(sc)
    vs, truth = [], []
    for k in range(30):
        if k == 1:  # one command, answered from the first reported position
            w.command(UgvGoto(w.t_gps_s, w.frame.enu2ecef(np.array([95.0, 4.0, 0.0]))))
        for _ in range(w.per):
            for e in w.step():
                if isinstance(e, VehicleState):
                    vs.append(e)
                elif isinstance(e, Truth) and e.vehicle == "ugv":
                    truth.append(w.frame.ecef2enu(e.pos_ecef_m))
    est = w.frame.ecef2enu(vs[-1].pos_ecef_m)
    assert np.linalg.norm(est[:2] - [95.0, 4.0]) <= sc.ugv.arrive_tol_m
    assert w.ugv.arrived and np.all(np.array(truth[-5:]) == truth[-1])  # holds
    assert vs[-1].mode == "GUIDED" and vs[-1].armed
    np.testing.assert_allclose(
        w.frame.ecef2enu(vs[-1].target_pos_ecef_m)[:2], [95.0, 4.0], rtol=0, atol=1e-6
    )
    # the reported position is the UGV's own navigation solution, metres from the truth
    err = np.linalg.norm(vs[-1].pos_ecef_m - w.frame.enu2ecef(w.ugv.pos_enu_m))
    assert 0.0 < err < 15.0


def test_ugv_reported_position_is_its_navigation_solution():
    """nav_tau_s > 0: smoother than the fix, the low-passed error (here checked as a smaller
    epoch-to-epoch jitter); nav_tau_s = 0: exactly the raw fix, as before."""
    sc = load_scenario("open-sky", seed=9, ugv__start_enu_m=[60.0, 10.0])
    for tau in (0.0, 5.0):
        d = generate(replace(sc, ugv=replace(sc.ugv, nav_tau_s=tau)), 9, 120.0)
        st, fx = d["ugv_state.pos_ecef_m"], d["fix.ugv.pos_ecef_m"]
        tr = d["truth.ugv.pos_ecef_m"]
        ok = d["fix.ugv.fix_type"] >= 3
        assert ok.all()
        if tau == 0.0:
            np.testing.assert_array_equal(st, fx)
            np.testing.assert_array_equal(d["ugv_state.vel_ecef_mps"], d["fix.ugv.vel_ecef_mps"])
        else:
            jitter_est = np.std(np.diff(st - tr, axis=0))
            jitter_fix = np.std(np.diff(fx - tr, axis=0))
            assert jitter_est < 0.5 * jitter_fix
            np.testing.assert_allclose(st[0], fx[0], rtol=0, atol=1e-9)  # starts at the fix
        # the beacon's position is the same solution; its accuracy the fix's
        seq = d["uwb.seq"]
        np.testing.assert_array_equal(d["uwb.anchor_pos_ecef_m"], st[seq])
        np.testing.assert_array_equal(d["uwb.anchor_hacc_m"], d["fix.ugv.hacc_m"][seq])


def test_uwb_statistics_los_and_nlos():
    # canyon: a UGV 80 m down the street sees the UAV (LOS); behind a block it does not
    sc = load_scenario(
        "urban-canyon", seed=7, site__street_heading_deg=0.0, ugv__start_enu_m=[0.0, 80.0]
    )
    d = generate(sc, 7, 400.0)
    assert np.all(d["uwb.los"] == 1)
    err = d["uwb.range_m"] - d["uwb.range_true_m"]
    assert np.mean(err) == pytest.approx(0.0, abs=0.006)
    assert np.std(err) == pytest.approx(0.028, abs=0.0042)
    sc = load_scenario(
        "urban-canyon", seed=7, site__street_heading_deg=0.0, ugv__start_enu_m=[45.0, 20.0]
    )
    d = generate(sc, 7, 400.0)
    assert np.all(d["uwb.los"] == 0)
    err = d["uwb.range_m"] - d["uwb.range_true_m"]
    assert np.mean(err) == pytest.approx(0.061, abs=0.006)  # P410 NLOS bias
    assert np.std(err) == pytest.approx(0.028, abs=0.0042)
    # each range carries the UGV's own navigation solution and its fix's accuracy
    np.testing.assert_array_equal(d["uwb.anchor_pos_ecef_m"], d["ugv_state.pos_ecef_m"])
    np.testing.assert_array_equal(d["uwb.anchor_hacc_m"], d["fix.ugv.hacc_m"])
    assert np.all(d["uwb.range_sigma_m"] == sc.uwb.filter_sigma_m)


def test_the_radio_reports_powers_never_the_los_flag():
    """What the radio reports of its signal: the total power follows free space (within its
    shadowing) and loses ``nlos_loss_db`` through a block; the first path lies ``RX - FP``
    below it -- small in line of sight, large when the direct path is blocked -- so the
    filter's probability of NLOS (coopnav_mav.core.models.uwb_range.nlos_probability)
    tells the two apart; the range event itself carries no LOS flag."""
    from coopnav_mav.core.models import uwb_range
    from sitl_sim.uwb import free_space_loss_db

    out = {}
    for name, start in (("los", [0.0, 80.0]), ("nlos", [45.0, 20.0])):
        sc = load_scenario("urban-canyon", seed=7, site__street_heading_deg=0.0,
                           ugv__start_enu_m=start)  # fmt: skip
        ds = generate(sc, 7, 200.0)
        d = ds.arrays
        sp = sc.uwb
        rx, fp = d["uwb.rx_power_dbm"], d["uwb.fp_power_dbm"]
        free = sp.tx_power_dbm - free_space_loss_db(d["uwb.range_true_m"], sp.carrier_hz)
        loss = 0.0 if name == "los" else sp.nlos_loss_db
        spread = np.hypot(sp.shadowing_db, sp.power_noise_db)
        assert np.mean(rx - free + loss) == pytest.approx(0.0, abs=3 * spread / np.sqrt(rx.size))
        assert np.std(rx - free) == pytest.approx(spread, rel=0.2)
        deficit = rx - fp
        assert np.all(deficit > -5 * sp.power_noise_db)  # the first path never exceeds all
        p = np.array([uwb_range.nlos_probability(sp, a, b) for a, b in zip(rx, fp, strict=True)])
        out[name] = (float(np.median(deficit)), float(np.mean(p > 0.5)))
        ev = next(e for e in ds.events() if type(e).__name__ == "UwbRange")
        assert not hasattr(ev, "los") and np.isfinite(ev.rx_power_dbm)
    assert out["los"][0] < 4.0 < 8.0 < out["nlos"][0]
    assert out["los"][1] < 0.05 and out["nlos"][1] > 0.8


def test_uwb_outliers_and_max_range():
    sc = load_scenario("open-sky", seed=8, uwb__outlier_prob=0.2, uwb__outlier_m=3.0)
    d = generate(sc, 8, 300.0)
    o = d["uwb.outlier_m"]
    assert np.mean(o != 0) == pytest.approx(0.2, abs=0.07)
    assert set(np.abs(o[o != 0])) == {3.0}
    sc = load_scenario("open-sky", seed=8, uwb__max_range_m=50.0)
    assert len(generate(sc, 8, 10.0)["uwb.t_gps_s"]) == 0


def test_building_pdop_spreads_like_fig2():
    """Over 200 random origins, times and wall facings, GNSS-only PDOP of the building
    preset runs from about 2 to beyond 10 (the x axis of the paper's Fig. 2)."""
    pdops = []
    for seed in range(200):
        sc = load_scenario("building", seed=seed)
        sky = make_sky(sc, seed)
        rx = sc.frame.enu2ecef(np.array([0.0, 0.0, sc.uav.height_agl_m]))
        b = sky.transmit(np.array([sc.t_start_gps_s]), rx[None, :])
        az, el, _ = frames.azel(b.pos_rot_ecef_m[0], rx)
        vis = sc.mask.visible(az, el)
        pdops.append(
            dop.dops_from_los(frames.enu_from_azel(az[vis], el[vis])).pdop
            if vis.sum() >= 4
            else np.inf
        )
    p = np.array(pdops)
    assert 1.5 < np.min(p) < 2.6
    assert np.mean(p > 10) > 0.05
    assert np.mean(p > 8) >= 0.10
    assert np.mean(np.isfinite(p)) > 0.7
