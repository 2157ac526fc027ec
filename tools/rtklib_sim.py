"""RTKLIB's ``rnx2rtkp`` as a comparator on a simulated run's RINEX files (benchmarks and
tests only: never a dependency of the app; :mod:`coopnav_tools.rtklib` is the same on real
files, beside ``coopnav solve --base``).

:func:`evaluate` runs, on a directory written by ``coopnav-sim generate --rinex``
(:mod:`sitl_sim.rinex`):

* single point positioning of each receiver, against its ``truth_*.pos``;
* kinematic RTK of the UAV against the UGV at its first true (surveyed) position -- it holds
  still in ``generate``'s runs --, and
  moving-base RTK (the UGV's position its own single point solution, epoch by epoch), both
  against the true relative vector, in the UGV's local ENU frame.

The options file is written at run time (:func:`options_text`), one documented line per
option (:data:`COMMON`, :func:`mode_options`); RTKLIB 2.4.3 reads ``#`` as the start of a
comment.  Times match line for line: RTKLIB's solution time (receiver tag minus its clock
estimate) is true GPS time, the truth files' (to the millisecond both print).

Figures: ``spp_rms_3d_m`` (per receiver), and per RTK mode ``fix_rate`` (epochs with
``Q = 1`` over the epochs after ``skip_s``), ``fixed_rms_3d_m``, ``fixed_max_m``,
``wrong_fixes`` (fixed epochs more than ``WRONG_FIX_M`` off), ``float_rms_3d_m`` and
``solved`` (epochs with any solution over the epochs after ``skip_s``).
:func:`coopnav_figures` gives the same figures of our differential filter on the run's
events (the files' source), with the UGV's range and without it, side by side.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from coopnav_mav.core import atmosphere
from coopnav_mav.core.frames import R_enu2ecef, ecef2lla
from coopnav_tools.rtklib import Option, find_rnx2rtkp, options_text  # noqa: F401 (re-exported)
from coopnav_tools.rtklib import rnx2rtkp as run  # the one runner

WRONG_FIX_M = 0.05
EL_MASK_DEG = 10.0
"""The scenarios' elevation mask, RTKLIB's ``pos1-elmask`` (:data:`COMMON`)."""
NAVSYS_BITS = {"G": 1, "R": 4, "E": 8, "C": 32}  # RTKLIB's pos1-navsys mask


COMMON = (
    Option("pos1-soltype", "forward", "a filter forward in time, as a real-time receiver"),
    Option("pos1-elmask", f"{EL_MASK_DEG:g}", "deg: the scenarios' elevation mask"),
    Option("pos1-snrmask_r", "off", "no C/N0 mask: the simulator's C/N0 is never below 35 dB-Hz"),
    Option("pos1-dynamics", "off", "the rover solved afresh each epoch; RTKLIB's constant-"
           "acceleration model drew tens-of-metre innovations and wrong fixes on the UAV"),
    Option("pos1-tidecorr", "off", "the simulated Earth has no tides"),
    Option("pos1-tropopt", "saas", "Saastamoinen, the simulator's model, in single point "
           "(RTKLIB's humidity and mapping differ slightly); the relative modes of 2.4.3 "
           "apply only the hydrostatic delay whatever this says (relative_error_enu_m)"),
    Option("pos1-sateph", "brdc", "nav.rnx: the true orbits and clocks as broadcast records"),
    Option("pos2-armode", "continuous", "RTKLIB's default: no fix fed back into the filter"),
    Option("pos2-gloarmode", "on", "GLONASS integers too: the simulator has no inter-channel "
           "biases"),
    Option("pos2-bdsarmode", "on", "BeiDou integers too"),
    Option("pos2-arthres", "3.0", "ratio-test threshold, RTKLIB's default"),
    Option("pos2-arminfix", "10", "fixes before holding, RTKLIB's default"),
    Option("pos2-slipthres", "0.05", "m: geometry-free slip threshold, RTKLIB's default"),
    Option("pos2-maxage", "30", "s: longest age of differential, RTKLIB's default"),
    Option("pos2-rejionno", "30", "m: innovation outlier threshold, RTKLIB's default"),
    Option("pos2-niter", "3", "filter iterations: the rover starts at RTKLIB's single point "
           "solution, which in relative modes always applies the broadcast ionosphere (metres "
           "off in a world without one); iterating re-evaluates the troposphere where the rover "
           "is (one iteration biased the kinematic height by 5-12 mm in trials)"),
    Option("pos2-baselen", "0", "no baseline-length constraint (the range is not RTKLIB's)"),
    Option("pos2-basesig", "0", "(with it)"),
    Option("stats-eratio1", "100", "code/phase sigma ratio, RTKLIB's default"),
    Option("stats-eratio2", "100", "the same on the second band"),
    Option("stats-errphase", "0.003", "m: phase sigma (constant part), RTKLIB's default"),
    Option("stats-errphaseel", "0.003", "m: phase sigma (1/sin(el) part), RTKLIB's default"),
    Option("out-outhead", "on", "the solution file's header"),
    Option("out-timesys", "gpst", "GPS time, as the truth files"),
    Option("out-timeform", "hms", "yyyy/mm/dd hh:mm:ss, as the truth files"),
    Option("out-timendec", "3", "milliseconds, as the truth files"),
)  # fmt: skip
"""Options every run shares (:func:`options_text` adds the mode's)."""

MODES = ("single", "kinematic", "movingbase")


def mode_options(
    mode: str, systems: str, dual_frequency: bool, iono: bool, base_ecef_m=None
) -> tuple[Option, ...]:
    """The options that depend on the mode and the run (module docstring)."""
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    nav = sum(NAVSYS_BITS[s] for s in systems)
    out = [
        Option("pos1-posmode", mode, "the comparison asked for"),
        Option("pos1-frequency", "l1+2" if dual_frequency and mode != "single" else "l1",
               "every band the files carry (single point: L1, with the broadcast "
               "ionosphere)"),
        Option("pos1-ionoopt", "brdc" if iono else "off",
               "Klobuchar with nav.rnx's coefficients, the simulated ionosphere's" if iono
               else "the simulated world has no ionosphere"),
        Option("pos1-navsys", str(nav), f"the files' systems ({systems})"),
        Option("out-solformat", "xyz" if mode == "single" else "enu",
               "ECEF, as the truth files" if mode == "single"
               else "the baseline in the base's local ENU frame"),
    ]  # fmt: skip
    if mode == "kinematic":
        if base_ecef_m is None:
            raise ValueError("kinematic needs the base position")
        out.append(Option("ant2-postype", "xyz", "the base at its surveyed (true) position"))
        for k, v in enumerate(base_ecef_m, 1):
            out.append(Option(f"ant2-pos{k}", f"{float(v):.4f}", "m, ECEF"))
    return tuple(out)


@dataclass(frozen=True, slots=True, eq=False)
class Solutions:
    """A ``.pos`` file's epochs: time strings (GPST, ms), positions (N, 3), Q, ns."""

    times: tuple[str, ...]
    xyz: np.ndarray
    q: np.ndarray
    ns: np.ndarray

    def index(self) -> dict[str, int]:
        return {t: i for i, t in enumerate(self.times)}


def read_pos(path: Path) -> Solutions:
    """An RTKLIB ``.pos`` file (xyz or enu) -- RTKLIB's or the simulator's truth."""
    times, rows, q, ns = [], [], [], []
    for line in Path(path).read_text().splitlines():
        if line.startswith("%") or not line.strip():
            continue
        f = line.split()
        times.append(f"{f[0]} {f[1]}")
        rows.append([float(v) for v in f[2:5]])
        q.append(int(f[5]))
        ns.append(int(f[6]))
    return Solutions(tuple(times), np.array(rows).reshape(-1, 3), np.array(q), np.array(ns))


def spp_figures(sol: Solutions, truth: Solutions) -> dict:
    """3D RMS of single point solutions against the truth, over the epochs both have."""
    ti = truth.index()
    k = [(i, ti[t]) for i, t in enumerate(sol.times) if t in ti]
    if not k:
        return {"epochs": 0, "spp_rms_3d_m": float("nan")}
    a, b = np.array(k).T
    err = np.linalg.norm(sol.xyz[a] - truth.xyz[b], axis=1)
    return {"epochs": len(k), "of": len(truth.times), "spp_rms_3d_m": float(np.sqrt(np.mean(err**2))),
            "spp_max_m": float(err.max())}  # fmt: skip


def baseline_errors_enu_m(sol: Solutions, rover: Solutions, base: Solutions, skip_s: float):
    """An RTK run's (ENU baselines) epochs after ``skip_s`` that have a solution: their
    indices among the base's epochs, the solution minus the true relative vector ``(n, 3)``
    m in the base's local ENU frame, and RTKLIB's Q."""
    ri, bi, si = rover.index(), base.index(), sol.index()
    skip = int(round(skip_s))
    rows = [(k, t) for k, t in enumerate(base.times) if t in ri][skip:]
    ks, err, q = [], [], []
    for k, t in rows:
        if t not in si:
            continue
        p_b = base.xyz[bi[t]]
        lat, lon, _ = ecef2lla(p_b)
        true_enu = R_enu2ecef(float(lat), float(lon)).T @ (rover.xyz[ri[t]] - p_b)
        ks.append(k)
        err.append(sol.xyz[si[t]] - true_enu)
        q.append(sol.q[si[t]])
    return np.array(ks, dtype=int), np.array(err).reshape(-1, 3), np.array(q), len(rows)


def baseline_figures(sol: Solutions, rover: Solutions, base: Solutions, skip_s: float) -> dict:
    """An RTK run (ENU baselines) against the true relative vector, after ``skip_s``."""
    _, err, q, epochs = baseline_errors_enu_m(sol, rover, base, skip_s)
    return _figures(np.linalg.norm(err, axis=1), q == 1, epochs)


def _figures(err: np.ndarray, fixed: np.ndarray, epochs: int) -> dict:
    """The figures of one RTK solution (module docstring) from its baseline errors and fix
    flags over the ``epochs`` compared (some without a solution)."""
    n = max(epochs, 1)
    rms = lambda e: float(np.sqrt(np.mean(e**2))) if len(e) else float("nan")  # noqa: E731
    return {
        "epochs": epochs,
        "solved": len(err) / n,
        "fix_rate": float(fixed.sum()) / n,
        "fixed_rms_3d_m": rms(err[fixed]),
        "fixed_max_m": float(err[fixed].max()) if fixed.any() else float("nan"),
        "wrong_fixes": int((err[fixed] > WRONG_FIX_M).sum()),
        "float_rms_3d_m": rms(err[~fixed]),
    }


def evaluate(run_dir: Path, scenario, skip_s: float = 60.0, work: Path | None = None) -> dict:
    """Every comparison of the module docstring on one run's files; ``work`` receives
    RTKLIB's options and solutions (``run_dir`` by default)."""
    d = Path(run_dir)
    work = Path(work or d)
    systems = "".join(scenario.systems)
    dual = scenario.dual_frequency
    iono = scenario.uav_gnss.iono or scenario.ugv_gnss.iono
    truth = {v: read_pos(d / f"truth_{v}.pos") for v in ("uav", "ugv")}
    nav = d / "nav.rnx"
    out: dict = {}
    for v in ("uav", "ugv"):
        opts = COMMON + mode_options("single", systems, dual, iono)
        pos = run(options_text(opts), [d / f"{v}.obs", nav], work / f"spp_{v}.pos")
        out[f"spp_{v}"] = spp_figures(read_pos(pos), truth[v])
    base0 = truth["ugv"].xyz[0]
    for mode in ("kinematic", "movingbase"):
        opts = COMMON + mode_options(mode, systems, dual, iono, base0)
        pos = run(options_text(opts), [d / "uav.obs", d / "ugv.obs", nav], work / f"{mode}.pos")
        out[mode] = baseline_figures(read_pos(pos), truth["uav"], truth["ugv"], skip_s)
    return out


RTKLIB_PHASE_SIGMA_M = (0.003, 0.003)
"""``stats-errphase``, ``stats-errphaseel`` of :data:`COMMON`: RTKLIB's undifferenced phase
variance ``a^2 + b^2 / sin^2(el)`` (rtkpos.c ``varerr``), the weights of
:func:`relative_error_enu_m`."""


def relative_error_enu_m(dataset, epochs, el_mask_rad: float) -> np.ndarray:
    """The error a fixed relative solution of RTKLIB 2.4.3 must have on a simulated run, from
    the run's own error terms, per epoch of ``epochs`` (indices of the UGV's GNSS epochs):
    ``(len(epochs), 3)`` metres in the UGV's local ENU frame (NaN where fewer than four
    satellites are common).

    With the integers right, the fixed position solves the double-differenced carriers
    ``DD(Phi) = DD(r) + DD(e)`` by weighted least squares, so its error is
    ``dx = (G' W G)^-1 G' W DD(e)`` with ``G`` the double-differenced line-of-sight rows of
    the UAV, ``W`` the inverse double-difference covariance of :data:`RTKLIB_PHASE_SIGMA_M`
    and, per satellite and receiver, ``e`` the mean over the bands of the carrier's
    multipath and noise plus the troposphere RTKLIB does not model: its relative modes apply
    only the hydrostatic zenith delay (humidity 0) mapped to the satellite (rtkpos.c
    ``zdres``), so the wet delay is left in ``e`` -- forty metres of height between the
    vehicles make that a centimetre or more in humid air.  The hydrostatic mapping here is
    the simulator's Black & Eisner, not RTKLIB's Niell: they differ by well under a
    millimetre on these short baselines.  A fixed baseline off by more than this (by a
    wavelength's combination) is a wrong fix; one off by this is the sky's.
    """
    lla = {}
    out = np.full((len(epochs), 3), np.nan)
    g = {v: dataset.section(f"gnss.{v}") for v in ("uav", "ugv")}
    truth = {v: dataset[f"truth.{v}.pos_ecef_m"] for v in ("uav", "ugv")}
    bands = [""] + (["_f2"] if "mp_phase_f2_m" in g["uav"] else [])
    a2, b2 = (s**2 for s in RTKLIB_PHASE_SIGMA_M)
    for row, k in enumerate(epochs):
        sl = {v: slice(g[v]["start"][k], g[v]["start"][k + 1]) for v in g}
        ids, ia, ib = np.intersect1d(g["uav"]["sat_id"][sl["uav"]], g["ugv"]["sat_id"][sl["ugv"]],
                                     return_indices=True)  # fmt: skip
        ia, ib = ia + sl["uav"].start, ib + sl["ugv"].start
        el = {"uav": g["uav"]["el_rad"][ia], "ugv": g["ugv"]["el_rad"][ib]}
        keep = (el["uav"] >= el_mask_rad) & (el["ugv"] >= el_mask_rad)
        if keep.sum() < 4:
            continue
        idx = {"uav": ia[keep], "ugv": ib[keep]}
        e = {}
        for v in g:
            lla[v] = ecef2lla(truth[v][k])
            i = idx[v]
            zhd, _ = atmosphere.tropo_zenith_m(lla[v][0], lla[v][2], 0.0)
            wet = g[v]["tropo_m"][i] - zhd * atmosphere.tropo_mapping(g[v]["el_rad"][i])
            carrier = np.mean([g[v][f"mp_phase{b}_m"][i] + g[v][f"noise_phase{b}_m"][i]
                               for b in bands], axis=0)  # fmt: skip
            e[v] = carrier + wet
        sat = g["uav"]["sat_pos_ecef_m"][idx["uav"]] - g["uav"]["orbit_err_m"][idx["uav"]]
        los = truth["uav"][k] - sat
        los /= np.linalg.norm(los, axis=1)[:, None]
        sin_el = np.sin(el["ugv"][keep])
        ref = int(np.argmax(sin_el))
        D = np.delete(np.eye(len(sin_el)) - np.eye(len(sin_el))[ref], ref, axis=0)
        W = np.linalg.inv(D @ np.diag(2.0 * (a2 + b2 / sin_el**2)) @ D.T)
        G = D @ los
        dx = np.linalg.solve(G.T @ W @ G, G.T @ W @ (D @ (e["uav"] - e["ugv"])))
        lat, lon, _ = lla["ugv"]
        out[row] = R_enu2ecef(float(lat), float(lon)).T @ dx
    return out


def unexplained_max_m(dataset, run_dir: Path, mode: str, skip_s: float = 60.0) -> float:
    """The largest 3-D difference between an RTK run's fixed baselines (``mode``'s solution
    in ``run_dir``, written by :func:`evaluate`) and :func:`relative_error_enu_m`'s
    prediction (NaN without a fix): millimetres when every fix is right."""
    d = Path(run_dir)
    truth = {v: read_pos(d / f"truth_{v}.pos") for v in ("uav", "ugv")}
    ks, err, q, _ = baseline_errors_enu_m(read_pos(d / f"{mode}.pos"), truth["uav"],
                                          truth["ugv"], skip_s)  # fmt: skip
    fixed = q == 1
    if not fixed.any():
        return float("nan")
    res = err[fixed] - relative_error_enu_m(dataset, ks[fixed], np.radians(EL_MASK_DEG))
    return float(np.nanmax(np.linalg.norm(res, axis=1)))


OURS = ("coopnav", "coopnav_no_range")
"""Our differential filter on the same run (:func:`coopnav_figures`): with the UGV's range
fused, and without it."""


def coopnav_figures(dataset, scenario, skip_s: float = 60.0, use_range: bool = True) -> dict:
    """The navigator's differential filter (``NavConfig.differential = "auto"``, the UGV
    parked as in ``generate``'s runs) over the run's events through the companion's feed,
    in :func:`baseline_figures`'s terms: its relative solution against the true relative
    vector (the same epochs, the same ``WRONG_FIX_M``)."""
    from coopnav_mav.core.companion import CompanionConfig
    from coopnav_mav.core.feed import CompanionFeed, drive, instants
    from coopnav_mav.core.nav.config import NavConfig
    from coopnav_mav.core.types import NavSolution

    from .fixrate import baseline_error_m

    sc = scenario
    nav = NavConfig(imu=sc.imu, clock=sc.clock, gnss=sc.uav_gnss, uwb=sc.uwb,
                    ugv_gnss=sc.ugv_gnss, use_uwb=use_range, differential="auto")  # fmt: skip
    feed = CompanionFeed(CompanionConfig(nav=nav, ugv_role="parked"), record=False)
    err, q, epochs = [], [], 0
    t0 = None
    for ep in drive(feed, instants(dataset.events())):
        t0 = ep.end.t_gps_s if t0 is None else t0
        if ep.end.t_gps_s - t0 < skip_s - 1e-6:
            continue
        epochs += 1
        sol = next((o for o in ep.outputs if type(o) is NavSolution), None)
        if sol is None or sol.fix_state == "single":
            continue
        e = baseline_error_m(sol, feed.truth["uav"].pos_ecef_m, feed.truth["ugv"].pos_ecef_m)
        err.append(e)
        q.append(sol.fix_state == "fixed")
    return _figures(np.array(err), np.array(q, dtype=bool), epochs)


def pool(runs: Sequence[dict]) -> dict:
    """One figure per key over several runs of :func:`evaluate`: RMS pooled over epochs,
    rates over all epochs, maxima and counts over all runs (``runs`` the number pooled)."""
    out: dict = {"runs": len(runs)}
    if not runs:
        return out
    for key in ("spp_uav", "spp_ugv"):
        n = np.array([r[key]["epochs"] for r in runs], dtype=float)
        ms = np.array([r[key]["spp_rms_3d_m"] ** 2 if r[key]["epochs"] else 0.0 for r in runs])
        out[f"{key}_rms_3d_m"] = float(np.sqrt(np.sum(n * ms) / max(n.sum(), 1.0)))
    for mode in ("kinematic", "movingbase", *OURS):
        if any(mode not in r for r in runs):
            continue
        rs = [r[mode] for r in runs]
        n = np.array([r["epochs"] for r in rs], dtype=float)
        fr = np.array([r["fix_rate"] for r in rs])
        nf = n * fr
        fixed_ms = np.array(
            [r["fixed_rms_3d_m"] ** 2 if f else 0.0 for r, f in zip(rs, nf, strict=True)]
        )
        out[f"{mode}_fix_rate"] = float(nf.sum() / max(n.sum(), 1.0))
        out[f"{mode}_fixed_rms_3d_m"] = (
            float(np.sqrt(np.sum(nf * fixed_ms) / nf.sum())) if nf.sum() else float("nan")
        )
        out[f"{mode}_fixed_max_m"] = float(np.nanmax([r["fixed_max_m"] for r in rs] + [np.nan]))
        out[f"{mode}_wrong_fixes"] = int(sum(r["wrong_fixes"] for r in rs))
        if all("unexplained_max_m" in r for r in rs):
            out[f"{mode}_unexplained_max_m"] = float(
                np.nanmax([r["unexplained_max_m"] for r in rs] + [np.nan])
            )
        out[f"{mode}_solved"] = float(
            np.sum(n * np.array([r["solved"] for r in rs])) / max(n.sum(), 1.0)
        )
    return out
