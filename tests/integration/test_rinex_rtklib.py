"""RTKLIB's rnx2rtkp on the simulator's RINEX files (coopnav_tools.rtklib_sim): the files give
RTKLIB the simulator's geometry to the millimetre, and the open-sky and building figures
(the benchmark, tools/benchcases/rtklib.py, pools five seeds; here one it was not run on)."""

from __future__ import annotations

import datetime as dt
import re

import numpy as np
import pytest

from coopnav_mav.core.gnss_time import gps_s_from_datetime
from coopnav_mav.core.orbits import C_MPS
from coopnav_tools import rtklib_sim as rtklib
from sitl_sim.rinex import write_rinex
from sitl_sim.scenario import load_scenario
from sitl_sim.world import generate, make_sky

pytestmark = [
    pytest.mark.integration,
    pytest.mark.slow,
    pytest.mark.skipif(
        rtklib.find_rnx2rtkp() is None,
        reason="rnx2rtkp (Debian package rtklib) is not installed: RTKLIB is the comparator",
    ),
]

QUIET = ("code_sigma_m", "phase_sigma_m", "doppler_sigma_hz", "mp_sigma_m", "mp_phase_sigma_m")
RTKLIB_SATS = (("G", 32), ("R", 27), ("E", 36), ("J", 10), ("C", 63))  # rtklib.h, 2.4.3 b34
_RS = re.compile(
    r"^4 (\d+)/(\d+)/(\d+) (\d+):(\d+):([\d.]+) sat=\s*(\d+) rs=\s*(\S+)\s+(\S+)\s+(\S+)"
)


def _files(tmp_path, name, seed, duration, **overrides):
    sc = load_scenario(name, seed=seed, duration_s=duration, **overrides)
    d = generate(sc, seed, duration)
    out = tmp_path / f"{name}-{seed}"
    out.mkdir()
    write_rinex(d, out)
    return sc, d, out


def _quiet(tropo: bool) -> dict:
    q = {f"{r}.{k}": 0.0 for r in ("uav_gnss", "ugv_gnss") for k in QUIET}
    return q | {f"{r}.tropo": tropo for r in ("uav_gnss", "ugv_gnss")}


def _sat_id(n: int) -> str:
    for s, k in RTKLIB_SATS:
        if n <= k:
            return f"{s}{n:02d}"
        n -= k
    raise ValueError(n)


def test_rtklib_computes_the_simulators_satellites_and_positions_to_the_millimetre(tmp_path):
    """Noise, multipath and troposphere off, all four systems: RTKLIB's single point
    solution of each receiver is within millimetres of its truth, and every satellite
    position RTKLIB computes from nav.rnx (its trace, printed to the mm) is within 1.5 mm
    of where the simulator flew it at the signal's true transmit time."""
    sc, d, out = _files(tmp_path, "open-sky", 21, 30.0, constellation="gnss", **_quiet(False))
    truth = {v: rtklib.read_pos(out / f"truth_{v}.pos") for v in ("uav", "ugv")}
    base = rtklib.COMMON + rtklib.mode_options("single", "GREC", False, False)
    opts = tuple(o for o in base if o.key != "pos1-tropopt")
    opts += (rtklib.Option("pos1-tropopt", "off", "the files have no troposphere"),)
    for v in ("uav", "ugv"):
        for systems in ("G", "GREC"):
            o = tuple(x for x in opts if x.key != "pos1-navsys")
            o += (rtklib.Option("pos1-navsys", str(sum(rtklib.NAVSYS_BITS[s] for s in systems)),
                                systems),)  # fmt: skip
            pos = rtklib.run(rtklib.options_text(o), [out / f"{v}.obs", out / "nav.rnx"],
                             tmp_path / f"{v}-{systems}.pos")  # fmt: skip
            fig = rtklib.spp_figures(rtklib.read_pos(pos), truth[v])
            assert fig["epochs"] == fig["of"] == 30
            assert fig["spp_rms_3d_m"] < 0.005, (v, systems, fig)
    # satellite positions from RTKLIB's trace against the sky at the true transmit time
    import subprocess

    conf = tmp_path / "uav-GREC.conf"
    trace_pos = tmp_path / "trace.pos"
    subprocess.run([rtklib.find_rnx2rtkp(), "-x", "4", "-k", str(conf), "-o", str(trace_pos),
                    str(out / "uav.obs"), str(out / "nav.rnx")], capture_output=True,
                   timeout=120, check=True)  # fmt: skip
    g = d.section("gnss.uav")
    e = np.repeat(np.arange(len(g["t_gps_s"])), np.diff(g["start"]))
    t_tx = {(int(round(g["t_gps_s"][k])), s): g["t_gps_s"][k] - r / C_MPS
            for k, s, r in zip(e, g["sat_id"], g["range_m"], strict=True)}  # fmt: skip
    sky = make_sky(sc, sc.seed)
    err: dict[str, list[float]] = {}
    for line in (tmp_path / "trace.pos.trace").read_text().splitlines():
        m = _RS.match(line)
        if not m:
            continue
        t = gps_s_from_datetime(dt.datetime(*(int(m[i]) for i in range(1, 6))), "gps")
        sat = _sat_id(int(m[7]))
        key = (int(round(t + float(m[6]) + 0.08)), sat)  # light time ~70-90 ms
        if key not in t_tx:
            continue
        p = np.array([float(m[8]), float(m[9]), float(m[10])])
        q = sky.source.states(t_tx[key], (sat,)).pos_ecef_m[0]
        err.setdefault(sat[0], []).append(float(np.linalg.norm(p - q)))
    assert set(err) == {"G", "R", "E", "C"}
    for s, v in err.items():
        assert len(v) >= 100 and max(v) < 1.5e-3, (s, len(v), max(v))


def test_noiseless_moving_base_rtk_is_the_true_baseline(tmp_path):
    """No noise or multipath, the UAV flying at the UGV's antenna height (RTKLIB's relative
    mode always applies its own hydrostatic troposphere, and models nothing wet): every
    epoch fixed, the baseline within 3 mm.  Forty metres apart in height the two
    troposphere models differ by millimetres (dry) to a centimetre or more (humid air:
    RTKLIB leaves the wet delay between the heights out), as the benchmark's seeds show."""
    level = {"uav.height_agl_m": 4.0, "uav.height_amp_m": 0.0, "ugv.antenna_height_m": 4.0}
    sc, _d, out = _files(tmp_path, "open-sky", 22, 60.0, **_quiet(True), **level)
    res = rtklib.evaluate(out, sc, skip_s=5.0)
    for mode in ("kinematic", "movingbase"):
        r = res[mode]
        assert r["fix_rate"] == 1.0 and r["fixed_max_m"] < 0.003, (mode, r)


def test_open_sky_meets_the_goals(tmp_path):
    """The open-sky scenario as it ships (GPS, L1 + L2), a seed outside the benchmark's:
    RTKLIB's single point within 3 m 3D RMS of each receiver's truth, its moving-base RTK
    fixed on at least 90 % of the epochs after the first minute, every fix within 5 cm of
    the true relative vector."""
    sc, _d, out = _files(tmp_path, "open-sky", 105, 300.0)
    res = rtklib.evaluate(out, sc)
    print({k: {a: round(b, 4) if isinstance(b, float) else b for a, b in v.items()}
           for k, v in res.items()})  # fmt: skip
    assert res["spp_uav"]["spp_rms_3d_m"] <= 3.0 and res["spp_ugv"]["spp_rms_3d_m"] <= 3.0
    mb = res["movingbase"]
    assert mb["solved"] == 1.0 and mb["fix_rate"] >= 0.9 and mb["fixed_max_m"] <= 0.05, mb


def test_building_figures_are_reported(tmp_path):
    """The building (GPS, L1; the UAV's receiver beside the wall, 8 m code multipath): the
    figures a differential filter is to be compared with.  What holds whatever RTKLIB's
    luck: the open-sky UGV's single point is as good as in the open, the UAV's is the
    challenged sky's (tens of metres, not hundreds), and RTKLIB solves the baseline."""
    sc, _d, out = _files(tmp_path, "building", 100, 300.0)
    res = rtklib.evaluate(out, sc)
    print({k: {a: round(b, 4) if isinstance(b, float) else b for a, b in v.items()}
           for k, v in res.items()})  # fmt: skip
    assert res["spp_ugv"]["spp_rms_3d_m"] <= 3.0
    uav = res["spp_uav"]
    assert uav["epochs"] >= 0.5 * uav["of"] and 3.0 < uav["spp_rms_3d_m"] < 100.0
    assert res["movingbase"]["solved"] > 0.5


def test_rtklib_fixed_baselines_err_by_the_simulated_carrier_errors(tmp_path):
    """Open sky as it ships (GPS, L1 + L2, carrier multipath and noise, humid air), a seed
    no figure was tuned on: each fixed baseline of RTKLIB's kinematic RTK differs from the
    true relative vector by what the run's own error terms predict (the carriers' multipath
    and noise, and the wet troposphere between the heights that RTKLIB's relative mode does
    not model; rtklib_sim.relative_error_enu_m) to within 2 mm, while the errors themselves
    are centimetres: the files carry the simulated errors, nothing more and nothing less."""
    sc, d, out = _files(tmp_path, "open-sky", 107, 180.0)
    res = rtklib.evaluate(out, sc)
    truth = {v: rtklib.read_pos(out / f"truth_{v}.pos") for v in ("uav", "ugv")}
    sol = rtklib.read_pos(out / "kinematic.pos")
    ks, err, q, _ = rtklib.baseline_errors_enu_m(sol, truth["uav"], truth["ugv"], 60.0)
    fixed = q == 1
    assert fixed.sum() >= 100, res["kinematic"]
    predicted = rtklib.relative_error_enu_m(d, ks[fixed], np.radians(rtklib.EL_MASK_DEG))
    assert rtklib.unexplained_max_m(d, out, "kinematic") < 0.002
    assert np.isfinite(predicted).all()
    residual = err[fixed] - predicted
    print("error rms mm", np.sqrt(np.mean(err[fixed] ** 2, axis=0)) * 1e3,
          "residual rms mm", np.sqrt(np.mean(residual**2, axis=0)) * 1e3)  # fmt: skip
    assert np.abs(residual).max() < 0.002
    assert np.sqrt(np.mean(err[fixed] ** 2)) > 3 * np.sqrt(np.mean(residual**2))
