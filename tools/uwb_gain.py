"""Does the UWB range cut the GNSS-challenged UAV's error?  ``coopnav experiment uwb-gain``.

The building and urban-canyon scenarios, GPS, consumer MEMS IMU, the UGV parked where the
scenario puts it (75-120 m out), each seed flown twice through the companion's one feed
(:func:`coopnav_mav.core.feed.drive`, the live app's epoch rule): with the UGV ``absent``
(no range) and ``parked`` (its range fused).  Per scenario:

* ``rms_3d_m``: 3D RMS over the epochs *both* runs have a solution (the fair comparison:
  without UWB a three-satellite sky never starts) and ``ratio`` = parked / absent;
  ``ratio_own_epochs`` the same over each run's own epochs (those only the range makes
  solvable counted), and per run both RMS on the common epochs;
* ``mean_run_rms_3d_m``: the paper's "average RMS of 10 data sets";
* ``availability``: epochs with a solution, and the first epoch that has one;
* two-sided consistency over each run's own epochs (:mod:`coopnav_mav.core.consistency`):
  the ANEES over the runs and its 95 % band, the tails, ``nees_ratio`` per run;
* ``uwb_used``/``uwb_rejected``.

The filter's noise models are ``--filter-model`` (:mod:`coopnav_tools.filter_model`;
``mismatched`` by default, its factors in each run's ``filter_factors``).

``--oracle anchor`` (a diagnosis, not a result): every range rewritten against the UGV's
true position (:mod:`coopnav_tools.oracle`); the runs without UWB are the same.  What it
recovers shows how much the UGV report's error costs the range.

``--filter differential`` flies the navigator with double differences against the parked
UGV's raw GNSS, and adds a third row, ``no-range``: the UGV parked and its raw GNSS used,
its range not fused.  Its rows then carry the fix figures (:mod:`coopnav_tools.fixrate`:
``fix_rate`` after the first minute, ``wrong_fix_share`` of fixed epochs more than 10 cm
off the true relative vector), pooled and per run.  ``--frequencies L1+L2`` gives both
receivers the second band whatever the scenario says.

Evaluated at the end of every epoch (every event of the instant fused), runs in parallel
processes (``--workers``).
"""

from __future__ import annotations

import argparse
import math
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from coopnav_mav.cliutil import positive_float, positive_int
from coopnav_mav.core import consistency

from . import filter_model
from .oracle import ORACLES

SCENARIOS = ("building", "urban-canyon")
ROLES = ("absent", "parked")
NO_RANGE = "no-range"
"""The differential filter's third row: the UGV parked, its range not fused."""


def rows(filter: str) -> tuple[str, ...]:
    return ROLES + ((NO_RANGE,) if filter == "differential" else ())


def fly(args: tuple) -> dict:
    """One seeded flight through a fresh companion feed; per-epoch errors and NEES."""
    from coopnav_mav.core.companion import CompanionConfig
    from coopnav_mav.core.feed import CompanionFeed, drive, instants
    from coopnav_mav.core.runrecord import solution_error
    from coopnav_mav.core.types import NavSolution
    from sitl_sim.scenario import load_scenario
    from sitl_sim.world import generate

    from .fixrate import baseline_error_m
    from .oracle import rewrite

    name, seed, duration_s, row, overrides, oracle, model, filter = args
    role = "parked" if row == NO_RANGE else row
    sc = load_scenario(name, seed=seed, duration_s=duration_s, **overrides)
    nav = filter_model.nav_config(sc, model, seed, use_uwb=row == "parked",
                                  differential="auto" if filter == "differential" else "off")  # fmt: skip
    feed = CompanionFeed(CompanionConfig(nav=nav, ugv_role=role), record=False)
    source = rewrite(oracle if row == "parked" else "off",
                     instants(generate(sc, seed, duration_s).events()))  # fmt: skip
    seqs, err, nees, trace, states, b_err = [], [], [], [], [], []
    epochs = 0
    for ep in drive(feed, source):
        epochs += 1
        sol = next((o for o in ep.outputs if type(o) is NavSolution), None)
        if sol is None:
            continue
        true_pos = feed.truth["uav"].pos_ecef_m
        seqs.append(sol.epoch_seq)
        err.append(sc.frame.vec_ecef2enu(true_pos - sol.pos_ecef_m))
        nees.append(solution_error(sol, true_pos)[1])
        trace.append(float(np.trace(sol.pos_cov_enu_m2)))
        states.append(sol.fix_state)
        ugv = feed.truth.get("ugv")
        b_err.append(math.nan if ugv is None else baseline_error_m(sol, true_pos, ugv.pos_ecef_m))
    c = feed.companion.nav.counters
    return {
        "scenario": name, "seed": seed, "role": row, "epochs": epochs, "gnss_hz": sc.gnss_hz,
        "seq": np.array(seqs, dtype=int), "err_enu_m": np.array(err).reshape(-1, 3),
        "nees": np.array(nees), "trace": np.array(trace), "fix_state": np.array(states, str),
        "baseline_err_m": np.array(b_err, dtype=float),
        "uwb_used": c["uwb_used"], "uwb_rejected": c["uwb_rejected"], "uwb_total": c["uwb"],
    }  # fmt: skip


def _fix(r: dict) -> dict:
    """A run's fix figures over its own epochs (:mod:`coopnav_tools.fixrate`)."""
    from .fixrate import FIX_AFTER_S, fix_figures

    hz = r["gnss_hz"]
    after = max(int(r["epochs"] - math.ceil(FIX_AFTER_S * hz)), 0)
    return fix_figures((r["seq"] + 1) / hz, r["fix_state"], r["baseline_err_m"], after)


def _rms(e: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum(e * e, axis=1)))) if e.size else math.nan


def summarise(runs: list[dict], seeds, duration_s: float, oracle: str = "off",
              model: str = filter_model.DEFAULT_FILTER_MODEL,
              filter: str = "single") -> dict:  # fmt: skip
    from .fixrate import pooled

    roles = rows(filter)
    out: dict = {"seeds": list(seeds), "duration_s": duration_s, "oracle": oracle,
                 "filter_model": model, "filter": filter, "scenarios": {}}  # fmt: skip
    for name in sorted({r["scenario"] for r in runs}):
        by = {(r["seed"], r["role"]): r for r in runs if r["scenario"] == name}
        common_err: dict[str, list] = {role: [] for role in roles}
        per = []
        res: dict = {}
        for seed in seeds:
            rs = {role: by[(seed, role)] for role in roles}
            ra, rb = rs["absent"], rs["parked"]
            common = ra["seq"]
            for r in rs.values():
                common = np.intersect1d(common, r["seq"])
            for role, r in rs.items():
                common_err[role].append(r["err_enu_m"][np.searchsorted(r["seq"], common)])
            p = {"seed": seed, "rms_3d_absent_m": _rms(ra["err_enu_m"]),
                 "rms_3d_parked_m": _rms(rb["err_enu_m"]),
                 "rms_3d_common_absent_m": _rms(common_err["absent"][-1]),
                 "rms_3d_common_parked_m": _rms(common_err["parked"][-1]),
                 "first_epoch_absent": int(ra["seq"][0]) if ra["seq"].size else None,
                 "first_epoch_parked": int(rb["seq"][0]) if rb["seq"].size else None,
                 **{f"{k}_parked": v for k, v in consistency.run_figures(rb["err_enu_m"], rb["trace"], rb["nees"]).items()}}  # fmt: skip
            if filter == "differential":
                p.update(_fix(rb))
                rn = rs[NO_RANGE]
                p["rms_3d_no_range_m"] = _rms(rn["err_enu_m"])
                p.update({f"{k}_no_range": v for k, v in _fix(rn).items()})
            per.append(p)
        for role in roles:
            rr = [by[(seed, role)] for seed in seeds]
            e = np.concatenate(common_err[role])
            res[role] = {
                "rms_enu_m": [float(v) for v in np.sqrt(np.mean(e * e, axis=0))],
                "rms_3d_m": _rms(e),
                "mean_run_rms_3d_m": float(np.nanmean([_rms(r["err_enu_m"]) for r in rr])),
                "availability": float(sum(r["seq"].size for r in rr) / sum(r["epochs"] for r in rr)),
                "first_epoch_max": max((int(r["seq"][0]) for r in rr if r["seq"].size), default=None),
                "runs_without_solution": sum(1 for r in rr if not r["seq"].size),
                **consistency.summary([(r["seq"], r["nees"], r["err_enu_m"], r["trace"]) for r in rr]),
                "uwb_used": sum(r["uwb_used"] for r in rr),
                "uwb_rejected": sum(r["uwb_rejected"] for r in rr),
                "uwb_total": sum(r["uwb_total"] for r in rr),
                **(pooled([_fix(r) for r in rr]) if filter == "differential" and role != "absent" else {}),
            }  # fmt: skip
        res["common_epochs"] = int(sum(len(e) for e in common_err["parked"]))
        res["ratio"] = res["parked"]["rms_3d_m"] / res["absent"]["rms_3d_m"]
        own = [_rms(np.concatenate([by[(s, role)]["err_enu_m"] for s in seeds])) for role in ROLES]
        res["ratio_own_epochs"] = own[1] / own[0]  # each run over its own epochs, pooled
        if model == "mismatched":
            for p in per:
                p["filter_factors"] = filter_model.factors(p["seed"])
        res["per_run"] = per
        out["scenarios"][name] = res
    return out


def run_uwb_gain(seeds=range(10), duration_s: float = 300.0, scenarios=SCENARIOS,
                 workers: int = 2, overrides: dict | None = None, oracle: str = "off",
                 model: str = filter_model.DEFAULT_FILTER_MODEL,
                 filter: str = "single") -> dict:  # fmt: skip
    jobs = [
        (n, s, duration_s, role, overrides or {}, oracle, model, filter)
        for n in scenarios
        for s in seeds
        for role in rows(filter)
    ]
    if workers > 1:
        with ProcessPoolExecutor(workers) as ex:
            runs = list(ex.map(fly, jobs))
    else:
        runs = [fly(j) for j in jobs]
    return summarise(runs, list(seeds), duration_s, oracle, model, filter)


def add_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--runs", type=positive_int, default=10, metavar="N",
                   help="runs, one seed each (default 10)")  # fmt: skip
    p.add_argument("--seed", type=int, default=0, metavar="S",
                   help="first seed: runs use S..S+N-1 (default 0)")  # fmt: skip
    p.add_argument("--duration", type=positive_float, default=300.0, metavar="S",
                   help="seconds per run (default 300)")  # fmt: skip
    p.add_argument("--workers", type=positive_int, default=2, metavar="N",
                   help="processes (default 2)")  # fmt: skip
    p.add_argument("--json", metavar="FILE", help="write the result as JSON")
    p.add_argument("--filter", choices=("single", "differential"), default="single",
                   help="the navigator: single receiver, or double differences with the "
                        "UGV's raw GNSS, and a row without the range (default single)")  # fmt: skip
    p.add_argument("--frequencies", choices=("L1", "L1+L2"), default=None,
                   help="both receivers' bands, whatever the scenario says")  # fmt: skip
    filter_model.add_arg(p)
    p.add_argument("--oracle", choices=ORACLES, default="off",
                   help="diagnosis only: anchor fuses every range against the UGV's true "
                        "position (default off)")  # fmt: skip


def _f(v) -> str:
    return "-" if v is None else f"{v:.2f}"


def _pc(v) -> str:
    return "-" if v is None else f"{v:.1%}"


def _band(r: dict) -> str:
    b = r["anees_band"]
    return "-" if b is None else f"{b[0]:.2f}, {b[1]:.2f}"


def print_summary(res: dict) -> None:
    print(f"filter model: {res['filter_model']}")
    if res.get("oracle", "off") != "off":
        print(f"oracle {res['oracle']}: a diagnosis from the simulator's truth, not a result")
    for name, r in res["scenarios"].items():
        n, u = r["absent"], r["parked"]
        print(f"{name}: 3D RMS {n['rms_3d_m']:.2f} m without a UGV, {u['rms_3d_m']:.2f} m with "
              f"its range (ratio {r['ratio']:.2f}, {r['common_epochs']} common epochs; "
              f"{r['ratio_own_epochs']:.2f} over each run's own epochs); ANEES {_f(u['anees'])} in [{_band(u)}] (without {_f(n['anees'])}), tails "
              f"{_pc(u['tail_low'])}/{_pc(u['tail_high'])}; "
              f"availability {n['availability']:.1%} -> {u['availability']:.1%}; "
              f"ranges used {u['uwb_used']}, rejected {u['uwb_rejected']}")  # fmt: skip
        if res.get("filter") == "differential":
            nr = r[NO_RANGE]
            print(f"  differential: fixed {_pc(u['fix_rate'])} of epochs after the first minute "
                  f"with the range (wrong {_pc(u['wrong_fix_share'])}), "
                  f"{_pc(nr['fix_rate'])} without it (wrong {_pc(nr['wrong_fix_share'])}); "
                  f"3D RMS without the range {nr['rms_3d_m']:.2f} m")  # fmt: skip
