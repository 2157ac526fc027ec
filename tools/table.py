"""The paper's Tables 1-2 in closed loop: ``coopnav experiment table``.

Each run flies one seeded world (:class:`sitl_sim.world.World`: origin, GPS time, wall or
street heading, UGV start drawn from the seed) through one companion per row -- the same
seed through every row, so they differ only in what the UGV is and does:

* ``absent``: no UGV at all (the UGV's role ``absent``: its link is not listened to, the
  filter has no UWB);
* ``parked``: the UGV stays where the scenario puts it (role ``parked``), its range fused;
* ``greedy``, ``regional``: the paper's strategies (3.3.1, 3.3.2), ``feasible``: ours (role
  ``planned``).

Every run goes through the companion's one feed (:func:`coopnav_mav.core.feed.drive`: the
live app's epoch rule, lockstep), the companion plans on the navigator's estimate at each
epoch's end, and its ``UgvGoto``/``UgvHold`` goes back into ``World.command`` (applied at
the next epoch).  Runs whose UGV never moves (``absent``, ``parked``) take the world's
vectorised twin (:func:`sitl_sim.world.generate`: the same events, computed six times
faster; a test holds them equal).

Per row (JSON)::

    ugv_role                              absent, parked or planned
    rms_e_m, rms_n_m, rms_v_m, rms_3d_m   mean over runs of each run's RMS ("average RMS of
                                          10 data sets", the paper's Tables 1-2)
    median_3d_m                           median 3D error over the epochs of every run
    rms_3d_ugv_m                          the UGV's own error (its last report less its
                                          true position), mean over runs of each run's RMS
    anees, anees_band, anees_in_band,     two-sided consistency (coopnav_mav.core.consistency):
    anees_inside, tail_low, tail_high,    the ANEES over the runs and its 95 % band, the
    nees_ratio_median, _in_range          tails, the runs' mean|e|^2 / mean tr(P)
    uwb_used                              ranges fused, all runs
    pdop_gnss_median, pdop_aug_median     medians over the epochs (the navigator's)
    keepout_radius_m, keepout_violation_s the keep-out radius; the seconds (all runs) the
    keepout_runs_violated,                UGV's true horizontal distance to the UAV's true
    ugv_min_distance_m                    position was below it, in how many runs; the
                                          closest true approach of any run (None: absent)
    per_run                               one dict per run (seed, origin, the figures above,
                                          epochs with a solution and compared, the UGV's
                                          path length, its closest true approach and its
                                          seconds inside the keep-out)
    fix_rate, wrong_fix_share, ...        with ``--filter differential``: how often and how
                                          wrongly the integers were fixed (coopnav_tools.
                                          fixrate), pooled over the runs and per run

and ``comparisons``: each row against ``parked`` and against the better of ``greedy`` and
``regional`` (:func:`paired_comparison`: the paired bootstrap 95 % intervals of the
difference and of the ratio of the 3D RMS over the seeds).

``--filter differential`` flies the navigator with double differences against the UGV's
raw GNSS (``NavConfig.differential = "auto"``); ``--no-range`` fuses no UWB range in any
row (the UGV still drives as planned: the fix rate without the range);
``--frequencies L1+L2`` gives both receivers the second band whatever the scenario says.

Errors are solution minus truth in the scenario's ENU frame, over the epochs at which every
strategy flown on that seed has a solution (:func:`common_epochs`).  The filter's noise
models are ``--filter-model`` (:mod:`coopnav_tools.filter_model`; ``mismatched`` by default,
``filter_model`` in the JSON).
Local processes by default (``concurrent.futures``); ``--dask ADDRESS`` sends the runs to an
existing Dask cluster (``pip install coopnav[cluster]``; its workers need coopnav installed).
"""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from coopnav_mav.cliutil import UserError, positive_float, positive_int
from coopnav_mav.core import consistency
from coopnav_mav.core.runrecord import (
    finite_or_none,
    keepout_figures,
    median_finite,
    path_length_m,
)

from .filter_model import DEFAULT_FILTER_MODEL, FILTER_MODELS
from .filter_model import nav_config as filter_nav_config

STRATEGIES = ("absent", "parked", "greedy", "regional", "feasible")
MOVING = ("greedy", "regional", "feasible")
CONSTELLATIONS = ("gps", "gnss")
FILTERS = ("single", "differential")
"""The navigator flown: the single-receiver filter, or with double differences."""
FREQUENCIES = ("L1", "L1+L2")
SCENARIOS = (
    "building",
    "urban-canyon",
    "paper-building",
    "paper-canyon",
    "building-two-ugvs",
    "map-street",
)
PAPER_TABLES = {
    "gps": {"absent": (1.89, 1.47, 4.46), "greedy": (0.92, 0.55, 2.96),
            "regional": (0.48, 0.47, 1.92)},
    "gnss": {"absent": (0.47, 0.19, 1.30), "greedy": (0.19, 0.16, 1.03),
             "regional": (0.22, 0.19, 0.99)},
}  # fmt: skip
"""The paper's Tables 1 (GPS) and 2 (multi-GNSS): average RMS of 10 data sets, E/N/V (m);
its rows no UGV, locally greedy, regionally optimal are our ``absent``, ``greedy``,
``regional``."""
DEFAULT_RUNS = 50
"""Runs per table: enough for a paired bootstrap to tell strategies apart that differ by
a tenth (ten runs cannot: seed to seed the RMS varies by a factor of ten)."""
DASK_CONNECT_S = 5.0
"""How long ``--dask`` waits for the scheduler."""
PLOT_FILES = ("error_enu.png", "ugv_path.png", "pdop.png", "pdop_planned.png", "rms_runs.png")


class TableError(UserError, ValueError):
    """A user's mistake in the table's options (one line, exit code 2)."""


@dataclass(frozen=True, slots=True)
class Job:
    """One run: a scenario drawn from ``seed``, flown with ``strategy`` for ``duration_s``.
    ``record``: also return the run's :class:`~coopnav_mav.core.runrecord.RunRecord`;
    ``world``: step the interactive world even when the UGV never moves."""

    scenario: str
    constellation: str
    seed: int
    duration_s: float
    strategy: str
    record: bool = False
    world: bool = False
    filter_model: str = DEFAULT_FILTER_MODEL
    filter: str = "single"
    use_range: bool = True
    frequencies: str | None = None  # None: the scenario's


@dataclass(frozen=True, slots=True)
class TableConfig:
    constellation: str = "gps"
    scenario: str = "building"
    runs: int = DEFAULT_RUNS
    seed: int = 0
    duration_s: float = 300.0
    strategies: tuple[str, ...] = STRATEGIES
    filter_model: str = DEFAULT_FILTER_MODEL
    filter: str = "single"
    use_range: bool = True
    frequencies: str | None = None

    def __post_init__(self) -> None:
        if self.filter not in FILTERS:
            raise TableError(f"filter must be one of {', '.join(FILTERS)}")
        if self.frequencies is not None and self.frequencies not in FREQUENCIES:
            raise TableError(f"frequencies must be one of {', '.join(FREQUENCIES)}")
        if self.constellation not in CONSTELLATIONS:
            raise TableError(f"constellation must be one of {', '.join(CONSTELLATIONS)}")
        if self.scenario not in SCENARIOS:
            raise TableError(f"scenario must be one of {', '.join(SCENARIOS)}")
        if int(self.runs) != self.runs or self.runs < 1:
            raise TableError(f"runs must be an integer >= 1 (got {self.runs!r})")
        if not (math.isfinite(self.duration_s) and self.duration_s >= 10.0):
            raise TableError(f"duration must be at least 10 s (got {self.duration_s!r})")
        if self.filter_model not in FILTER_MODELS:
            raise TableError(f"filter model must be one of {', '.join(FILTER_MODELS)}")
        bad = [s for s in self.strategies if s not in STRATEGIES]
        if bad or not self.strategies or len(set(self.strategies)) != len(self.strategies):
            raise TableError(
                f"strategies: a comma-separated list of distinct names from {', '.join(STRATEGIES)}"
                + (f" (unknown: {', '.join(bad)})" if bad else "")
            )

    @property
    def seeds(self) -> list[int]:
        return [self.seed + i for i in range(self.runs)]

    def jobs(self, record_seed: int | None = None) -> list[Job]:
        """Every (seed, strategy) pair, the dearest first (a stepped world costs twice a
        vectorised one: the workers then finish together); the run of ``record_seed``
        keeps its record."""
        jobs = [
            Job(self.scenario, self.constellation, s, self.duration_s, name, s == record_seed,
                filter_model=self.filter_model, filter=self.filter, use_range=self.use_range,
                frequencies=self.frequencies)
            for s in self.seeds
            for name in self.strategies
        ]  # fmt: skip
        return sorted(jobs, key=lambda j: (j.strategy not in MOVING, j.strategy == "absent"))


# ----------------------------------------------------------------------------- one run


ROLES = {"absent": "absent", "parked": "parked"}
"""The rows that plan nothing, and the UGV's role in each (the others are ``planned``)."""


def companion_config(sc, row: str, model: str = DEFAULT_FILTER_MODEL, seed: int = 0,
                     filter: str = "single", use_range: bool = True):  # fmt: skip
    """The companion of a run: the filter's sensor models ``model`` for the scenario on run
    ``seed`` (:mod:`coopnav_tools.filter_model`), the UGV's role of the row (``absent``: no
    UGV and no UWB; ``parked``: a ranging anchor) or the row's planner strategy; the
    navigator ``filter`` (module docstring) and whether it fuses the range."""
    from coopnav_mav.core.companion import CompanionConfig
    from coopnav_mav.core.planner.config import PlannerConfig

    nav = filter_nav_config(sc, model, seed, use_uwb=row != "absent" and use_range,
                            differential="auto" if filter == "differential" else "off")  # fmt: skip
    kw: dict = {"ugvs": ("ugv", "ugv2"), "anchor_ids": (2, 3)} if sc.ugv2 is not None else {}
    if sc.ugv.geofence_buildings:  # the UGV cannot enter them: the planner's map
        from coopnav_mav.core.sitemap import SiteMap

        b = sc.buildings
        kw["site_map"] = SiteMap.from_enu(sc.frame, [x.footprint_en_m for x in b],
                                          [x.height_m for x in b])  # fmt: skip
    if row in ROLES:
        return CompanionConfig(nav=nav, ugv_role=ROLES[row], **kw)
    return CompanionConfig(nav=nav, planner=PlannerConfig(strategy=row), **kw)


def fly(job: Job) -> dict:
    """One run through the companion's feed (:func:`coopnav_mav.core.feed.drive`, the live
    app's epoch rule): per-epoch errors (ENU, m), NEES, PDOPs and the UGV's true track;
    plus the run's record when ``job.record``.  Each epoch's ``UgvGoto``/``UgvHold`` goes
    back into ``World.command`` before the world steps on."""
    from coopnav_mav.core.feed import CompanionFeed, drive, instants
    from coopnav_mav.core.types import NavSolution, UgvGoto, UgvHold
    from sitl_sim.scenario import load_scenario
    from sitl_sim.world import World, generate

    extra = {} if job.frequencies is None else {"frequencies": job.frequencies}
    sc = load_scenario(job.scenario, seed=job.seed, duration_s=job.duration_s,
                       constellation=job.constellation, **extra)  # fmt: skip
    frame = sc.frame
    cfg = companion_config(sc, job.strategy, job.filter_model, job.seed, job.filter,
                           job.use_range)  # fmt: skip
    feed = CompanionFeed(cfg, record=job.record, frame=frame, mask=sc.mask)
    stepped = job.strategy in MOVING or job.world or sc.ugv2 is not None
    world = World(sc, job.seed) if stepped else None
    if world is not None:
        source: Iterable = (world.step() for _ in range(world.n_ticks))
    else:
        source = instants(generate(sc, job.seed, job.duration_s).events())
    rows: list[tuple] = []
    truth = feed.truth
    ugvs = feed.cfg.ugvs
    for ep in drive(feed, source):
        for out in ep.outputs:
            if isinstance(out, UgvGoto | UgvHold) and world is not None:
                world.command(out)
            elif isinstance(out, NavSolution):
                rows.append(_row(frame, out, truth["uav"], [truth.get(v) for v in ugvs],
                                 feed.companion.ugv_pos_ecef_m))  # fmt: skip
    record = feed.record.build() if feed.record is not None else None
    return _result(job, sc, feed.companion, rows, record)


def _row(frame, sol, truth_uav, truth_ugvs, ugv_reported_ecef_m=None) -> tuple:
    from coopnav_mav.core.runrecord import solution_error

    from .fixrate import baseline_error_m

    e = frame.vec_ecef2enu(np.asarray(sol.pos_ecef_m) - truth_uav.pos_ecef_m)
    nees = solution_error(sol, truth_uav.pos_ecef_m)[1]  # in the covariance's own frame
    P = np.asarray(sol.pos_cov_enu_m2, dtype=float)
    uav = frame.ecef2enu(truth_uav.pos_ecef_m)
    ugvs = [frame.ecef2enu(t.pos_ecef_m) if t is not None else np.full(3, np.nan)
            for t in truth_ugvs]  # fmt: skip
    sigma = np.sqrt(np.clip(np.diag(P), 0.0, None))
    truth_ugv = truth_ugvs[0]
    b_err = (
        baseline_error_m(sol, truth_uav.pos_ecef_m, truth_ugv.pos_ecef_m)
        if truth_ugv is not None
        else math.nan
    )
    # the UGV's own error: where it last said it was (its report of the instant) less truth
    ugv_err = (
        float(np.linalg.norm(np.asarray(ugv_reported_ecef_m) - truth_ugv.pos_ecef_m))
        if truth_ugv is not None and ugv_reported_ecef_m is not None
        else math.nan
    )
    return (sol.epoch_seq, e, nees, sol.pdop_gnss, sol.pdop_aug, uav, ugvs[0], sigma,
            sol.fix_state, b_err, ugv_err, np.array(ugvs))  # fmt: skip


def _result(job: Job, sc, comp, rows: list[tuple], record) -> dict:
    k = len(rows)
    col = lambda i, w=None: np.array([r[i] for r in rows], dtype=float).reshape(  # noqa: E731
        (k, w) if w else (k,)
    )
    c = comp.nav.counters
    return {
        "job": job,
        "seed": job.seed,
        "strategy": job.strategy,
        "lat_deg": math.degrees(sc.frame.lat0_rad),
        "lon_deg": math.degrees(sc.frame.lon0_rad),
        "t_start_gps_s": float(sc.t_start_gps_s),
        "epochs": int(round(job.duration_s * sc.gnss_hz)),
        "seq": np.array([r[0] for r in rows], dtype=np.int64),
        "err_enu_m": col(1, 3),
        "nees": col(2),
        "pdop_gnss": col(3),
        "pdop_aug": col(4),
        "uav_true_enu_m": col(5, 3),
        "ugv_true_enu_m": col(6, 3),
        "sigma_enu_m": col(7, 3),
        "fix_state": np.array([r[8] for r in rows], dtype=str),
        "baseline_err_m": col(9),
        "ugv_err_m": col(10),
        "ugvs_true_enu_m": np.array([r[11] for r in rows], dtype=float).reshape(
            k,
            len(comp.cfg.ugvs),
            3,  # (k, -1, 3) cannot shape a run without a solution
        ),
        "keepout_radius_m": float(comp.cfg.planner.keepout_radius_m),
        "epoch_s": 1.0 / float(sc.gnss_hz),
        "uwb_used": int(c["uwb_used"]),
        "uwb_rejected": int(c["uwb_rejected"]),
        "uwb_total": int(c["uwb"]),
        "rejected": dict(comp.rejected),
        "keepout_steps": dict(comp.planning.keepout),
        "record": record,
    }


# ----------------------------------------------------------------------------- summary


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x * x))) if x.size else math.nan


def _on(r: dict, seqs: np.ndarray) -> dict:
    """The run's per-epoch arrays restricted to the epochs ``seqs`` (a subset of its own)."""
    i = np.searchsorted(r["seq"], seqs)
    return {k: r[k][i] for k in ("seq", "err_enu_m", "nees", "pdop_gnss", "pdop_aug",
                                 "uav_true_enu_m", "ugv_true_enu_m", "sigma_enu_m",
                                 "fix_state", "baseline_err_m", "ugv_err_m")}  # fmt: skip


def _consistency_input(a: dict) -> tuple:
    """``(epoch_seq, nees, err, tr P)`` of a run's arrays (:func:`consistency.summary`;
    ``[2:]`` is :func:`consistency.run_figures`'s first two)."""
    return a["seq"], a["nees"], a["err_enu_m"], np.sum(a["sigma_enu_m"] ** 2, axis=1)


def run_summary(r: dict, seqs: np.ndarray) -> dict:
    """One run's figures over the epochs ``seqs`` (the ``per_run`` entry)."""
    a = _on(r, seqs)
    e = a["err_enu_m"]
    moved = r["strategy"] != "absent"
    ugv = r["ugv_true_enu_m"]  # the whole run's track for the path
    path = path_length_m(ugv[:, :2], deadband_m=0.0)
    radius = r["keepout_radius_m"]
    keep = keepout_figures(r["uav_true_enu_m"], r["ugvs_true_enu_m"], radius, r["epoch_s"])
    d3 = np.linalg.norm(e, axis=1)
    return {
        "seed": r["seed"],
        "lat_deg": r["lat_deg"],
        "lon_deg": r["lon_deg"],
        "t_start_gps_s": r["t_start_gps_s"],
        "epochs": r["epochs"],
        "epochs_with_solution": int(len(r["seq"])),
        "epochs_compared": int(len(seqs)),
        "rms_e_m": finite_or_none(_rms(e[:, 0])),
        "rms_n_m": finite_or_none(_rms(e[:, 1])),
        "rms_v_m": finite_or_none(_rms(e[:, 2])),
        "rms_3d_m": finite_or_none(_rms(d3)),
        "median_3d_m": median_finite(d3),
        "rms_3d_ugv_m": finite_or_none(_rms(a["ugv_err_m"][np.isfinite(a["ugv_err_m"])])),
        **consistency.run_figures(*_consistency_input(a)[2:], a["nees"]),
        "uwb_used": r["uwb_used"],
        "uwb_rejected": r["uwb_rejected"],
        "pdop_gnss_median": median_finite(a["pdop_gnss"]),
        "pdop_aug_median": median_finite(a["pdop_aug"]),
        "ugv_path_m": path if moved else None,
        "ugv_min_distance_m": keep["ugv_min_distance_m"] if moved else None,
        "ugv_final_distance_m": keep["ugv_final_distance_m"] if moved else None,
        "keepout_radius_m": radius if moved else None,
        "keepout_violation_s": keep["keepout_violation_s"] if moved else None,
        "rejected": {str(k): int(v) for k, v in sorted(r["rejected"].items())},
        "keepout_steps": {str(k): int(v) for k, v in sorted(r["keepout_steps"].items())},
        **(_fix(r) if r["job"].filter == "differential" else {}),
    }  # fmt: skip


def _fix(r: dict) -> dict:
    """The run's fix figures (:mod:`coopnav_tools.fixrate`) over all its own epochs."""
    from .fixrate import FIX_AFTER_S, fix_figures

    hz = r["epochs"] / r["job"].duration_s
    after = int(r["epochs"] - math.ceil(FIX_AFTER_S * hz))
    return fix_figures((r["seq"] + 1) / hz, r["fix_state"], r["baseline_err_m"], max(after, 0))


def _mean(values: list) -> float | None:
    v = [x for x in values if x is not None]
    return float(np.mean(v)) if v else None


def _keepout_summary(per: list[dict]) -> dict:
    """The keep-out over a row's runs: its radius, the seconds spent inside it (all runs),
    how many runs went inside, the closest true approach of any (None without a UGV)."""
    runs = [p for p in per if p["keepout_radius_m"] is not None]
    if not runs:
        return {"keepout_radius_m": None, "keepout_violation_s": None,
                "keepout_runs_violated": None, "ugv_min_distance_m": None}  # fmt: skip
    dmin = [p["ugv_min_distance_m"] for p in runs if p["ugv_min_distance_m"] is not None]
    return {
        "keepout_radius_m": runs[0]["keepout_radius_m"],
        "keepout_violation_s": float(sum(p["keepout_violation_s"] for p in runs)),
        "keepout_runs_violated": int(sum(p["keepout_violation_s"] > 0 for p in runs)),
        "ugv_min_distance_m": min(dmin) if dmin else None,
    }


BOOTSTRAP_RESAMPLES = 10000
BOOTSTRAP_SEED = 0
"""The bootstrap's own seed: a table's intervals are the same every time it is made."""
PAPER_ROWS = ("greedy", "regional")


def paired_comparison(rows: dict, name: str, ref: str) -> dict | None:
    """Row ``name`` against row ``ref`` over the seeds both have a 3D RMS for: the mean of
    the per-seed differences (m) and the ratio of the mean RMS, each with a paired
    bootstrap 95 % interval (:func:`scipy.stats.bootstrap`, percentile, the seeds resampled
    together; seeded: :data:`BOOTSTRAP_SEED`), the number of seeds and on how many ``name``
    is the better.  None with fewer than two such seeds."""
    from scipy import stats

    a = {p["seed"]: p["rms_3d_m"] for p in rows[name]["per_run"] if p["rms_3d_m"] is not None}
    b = {p["seed"]: p["rms_3d_m"] for p in rows[ref]["per_run"] if p["rms_3d_m"] is not None}
    seeds = sorted(set(a) & set(b))
    if len(seeds) < 2:
        return None
    x = np.array([a[k] for k in seeds])
    y = np.array([b[k] for k in seeds])

    def ci(stat) -> list[float]:
        r = stats.bootstrap((x, y), stat, paired=True, vectorized=True, method="percentile",
                            n_resamples=BOOTSTRAP_RESAMPLES,
                            random_state=np.random.default_rng(BOOTSTRAP_SEED))  # fmt: skip
        return [float(r.confidence_interval.low), float(r.confidence_interval.high)]

    diff_ci = ci(lambda u, v, axis=-1: np.mean(u - v, axis=axis))
    ratio_ci = ci(lambda u, v, axis=-1: np.mean(u, axis=axis) / np.mean(v, axis=axis))
    return {
        "ref": ref,
        "n": len(seeds),
        "mean_diff_m": float(np.mean(x - y)),
        "diff_ci95_m": diff_ci,
        "ratio": float(np.mean(x) / np.mean(y)),
        "ratio_ci95": ratio_ci,
        "better_runs": int(np.sum(x < y)),
        "ci_excludes_0": bool(diff_ci[0] > 0 or diff_ci[1] < 0),
    }


def read_table_json(path) -> dict:
    """A table written by ``--json`` (for ``--against``), or a one-line TableError."""
    import json
    from pathlib import Path

    try:
        doc = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise TableError(f"--against: no such file: {path}") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise TableError(f"--against: cannot read {path}: {exc}") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("strategies"), dict):
        raise TableError(f"--against: {path} is not a table's JSON (no 'strategies')")
    return doc


def against(res: dict, other: dict) -> dict:
    """Each row of ``res`` against the same row of another table ``other`` (the same seeds:
    say one UGV against two), :func:`paired_comparison`'s figures."""
    out = {}
    for name, row in res["strategies"].items():
        if name in other.get("strategies", {}):
            rows = {"this": row, "other": other["strategies"][name]}
            out[name] = paired_comparison(rows, "this", "other")
            if out[name] is not None:
                out[name]["ref"] = f"{name} of {other.get('scenario', 'the other table')}"
    return out


def comparisons(rows: dict) -> dict:
    """Each row against ``parked`` and against the better (lower mean 3D RMS over the seeds
    both have) of the paper's two strategies, when those rows were flown."""
    out: dict = {}
    paper = [n for n in PAPER_ROWS if n in rows and rows[n]["rms_3d_m"] is not None]
    best = min(paper, key=lambda n: rows[n]["rms_3d_m"]) if paper else None
    for name in rows:
        c = {}
        if "parked" in rows and name != "parked":
            c["vs_parked"] = paired_comparison(rows, name, "parked")
        if best is not None and name not in (best, "absent"):
            c["vs_paper"] = paired_comparison(rows, name, best)
        if c:
            out[name] = c
    return out


def common_epochs(results: Sequence[dict]) -> dict[int, np.ndarray]:
    """Per seed, the epochs at which every strategy flown on it has a solution (without UWB
    a three-satellite sky never starts: comparing over each run's own epochs would credit
    ``none`` with the easy end of the run only)."""
    out: dict[int, np.ndarray] = {}
    for r in results:
        s = r["seed"]
        out[s] = r["seq"] if s not in out else np.intersect1d(out[s], r["seq"])
    return out


def summarise(cfg: TableConfig, results: Sequence[dict]) -> dict:
    """The table's JSON (module docstring) from every run's :func:`fly` result."""
    common = common_epochs(results)
    by = {name: sorted((r for r in results if r["strategy"] == name), key=lambda r: r["seed"])
          for name in cfg.strategies}  # fmt: skip
    from .fixrate import pooled

    out: dict = {
        "constellation": cfg.constellation,
        "scenario": cfg.scenario,
        "runs": cfg.runs,
        "duration_s": cfg.duration_s,
        "filter_model": cfg.filter_model,
        "filter": cfg.filter,
        "range_fused": cfg.use_range,
        "frequencies": cfg.frequencies,
        "strategies": {},
    }
    for name, rr in by.items():
        per = [run_summary(r, common[r["seed"]]) for r in rr]
        on = [_on(r, common[r["seed"]]) for r in rr]

        def cat(k: str, on=on) -> np.ndarray:
            return np.concatenate([a[k] for a in on]) if on else np.zeros(0)

        err = cat("err_enu_m").reshape(-1, 3)
        out["strategies"][name] = {
            "ugv_role": ROLES.get(name, "planned"),
            "rms_e_m": _mean([p["rms_e_m"] for p in per]),
            "rms_n_m": _mean([p["rms_n_m"] for p in per]),
            "rms_v_m": _mean([p["rms_v_m"] for p in per]),
            "rms_3d_m": _mean([p["rms_3d_m"] for p in per]),
            "median_3d_m": median_finite(np.linalg.norm(err, axis=1)),
            "rms_3d_ugv_m": _mean([p["rms_3d_ugv_m"] for p in per]),
            **consistency.summary([_consistency_input(a) for a in on]),
            "uwb_used": int(sum(r["uwb_used"] for r in rr)),
            **_keepout_summary(per),
            "pdop_gnss_median": median_finite(cat("pdop_gnss")),
            "pdop_aug_median": median_finite(cat("pdop_aug")),
            **(pooled(per) if cfg.filter == "differential" and name != "absent" else {}),
            "per_run": per,
        }
    out["comparisons"] = comparisons(out["strategies"])
    out["paper"] = beside_paper(cfg.constellation, out["strategies"])
    return out


def beside_paper(constellation: str, rows: dict) -> dict:
    """The paper's row of each of ours it has (:data:`PAPER_TABLES`), both as E/N/V and
    the 3D of those (``sqrt(E^2 + N^2 + V^2)``, the way the paper's rows combine: 5.06 m
    for its GPS row without a UGV), with our ratio to it."""
    out = {}
    for name, env in PAPER_TABLES[constellation].items():
        if name not in rows:
            continue
        r = rows[name]
        ours = (r["rms_e_m"], r["rms_n_m"], r["rms_v_m"])
        paper3 = math.sqrt(sum(v * v for v in env))
        ours3 = math.sqrt(sum(v * v for v in ours)) if None not in ours else None
        out[name] = {
            "paper_env_m": list(env),
            "paper_3d_m": paper3,
            "ours_env_m": list(ours),
            "ours_3d_m": ours3,
            "ratio_3d": None if ours3 is None else ours3 / paper3,
        }
    return out


# ----------------------------------------------------------------------------- running


def _map_local(jobs: list[Job], workers: int) -> Iterator[dict]:
    if workers <= 1:
        yield from map(fly, jobs)
        return
    from concurrent.futures import ProcessPoolExecutor, as_completed

    import coopnav_mav.core.companion  # noqa: F401 -- imported once here, forked workers
    import sitl_sim.world  # noqa: F401 -- inherit it (1-2 s each otherwise)

    with ProcessPoolExecutor(workers) as ex:
        futures = [ex.submit(fly, j) for j in jobs]
        for f in as_completed(futures):
            yield f.result()


def _dask_client(address):
    """``(client, owned)``: a ``distributed.Client`` given as such, or one connected now to
    the scheduler at ``address`` (before any run starts, so a wrong address fails first)."""
    try:
        from distributed import Client
    except ImportError:
        raise TableError(
            "--dask needs the distributed package: pip install 'coopnav[cluster]'"
        ) from None
    if isinstance(address, Client):
        return address, False
    try:
        return Client(address, timeout=DASK_CONNECT_S), True
    except (OSError, TimeoutError, ValueError) as exc:
        raise TableError(f"cannot reach the Dask scheduler at {address}: {exc}") from None


def _map_dask(jobs: list[Job], client, owned: bool) -> Iterator[dict]:
    from distributed import as_completed

    try:
        for f in as_completed(client.map(fly, jobs, pure=False)):
            yield f.result()
    finally:
        if owned:
            client.close()


def run_table(
    cfg: TableConfig,
    *,
    workers: int = 2,
    dask=None,
    progress: bool = False,
    record_seed: int | None = None,
) -> tuple[dict, list[dict]]:
    """Fly every run; ``(summary, results)`` (the results keep the arrays and records)."""
    from .progress import progress as _progress

    jobs = cfg.jobs(record_seed)
    runs = _map_dask(jobs, *_dask_client(dask)) if dask is not None else _map_local(jobs, workers)
    results: list[dict] = []
    label = f"table {cfg.constellation} {cfg.scenario}"
    with _progress(progress, len(jobs), label) as advance:
        for r in runs:
            results.append(r)
            advance()
    return summarise(cfg, results), results


# ----------------------------------------------------------------------------- CLI


def parse_strategies(text: str) -> tuple[str, ...]:
    names = tuple(s.strip() for s in text.split(",") if s.strip())
    bad = [s for s in names if s not in STRATEGIES]
    if bad or not names:
        raise argparse.ArgumentTypeError(
            f"unknown strategy {', '.join(bad) or '(none given)'} (choose from {', '.join(STRATEGIES)})"
        )
    return names


def add_run_args(p: argparse.ArgumentParser) -> None:
    """``--runs --seed --duration --filter-model`` and ``--workers | --dask`` (shared with
    ``all``)."""
    from .filter_model import add_arg

    p.add_argument("--runs", type=positive_int, default=DEFAULT_RUNS, metavar="N",
                   help=f"runs (default {DEFAULT_RUNS})")  # fmt: skip
    add_arg(p)
    p.add_argument(
        "--seed",
        type=int,
        default=0,
        metavar="S",
        help="first world seed (runs use S..S+N-1; default 0)",
    )
    p.add_argument(
        "--duration",
        type=positive_float,
        default=300.0,
        metavar="S",
        help="seconds per run (default 300)",
    )
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        "--workers",
        type=positive_int,
        default=min(2, os.cpu_count() or 1),
        metavar="N",
        help="local worker processes (default 2)",
    )
    where.add_argument("--dask", metavar="ADDRESS",
                       help="an existing Dask scheduler, e.g. tcp://host:8786")  # fmt: skip


def add_filter_args(p: argparse.ArgumentParser) -> None:
    """``--filter``, ``--no-range`` and ``--frequencies`` (shared with ``uwb-gain``)."""
    p.add_argument("--filter", choices=FILTERS, default="single",
                   help="the navigator: single receiver, or double differences with the "
                        "UGV's raw GNSS (default single)")  # fmt: skip
    p.add_argument("--no-range", action="store_true",
                   help="fuse no UWB range (the UGV still drives as planned)")  # fmt: skip
    p.add_argument("--frequencies", choices=FREQUENCIES, default=None,
                   help="both receivers' bands, whatever the scenario says")  # fmt: skip


def add_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--constellation", choices=CONSTELLATIONS, default="gps",
                   help="gps, or gnss: GPS, Galileo, GLONASS and BeiDou (default gps)")  # fmt: skip
    p.add_argument("--scenario", choices=SCENARIOS, default="building",
                   help="the UAV beside a building or in an urban canyon (default building)")  # fmt: skip
    add_run_args(p)
    p.add_argument(
        "--strategies",
        type=parse_strategies,
        default=STRATEGIES,
        metavar="LIST",
        help=f"comma-separated, from {','.join(STRATEGIES)} (default all)",
    )
    add_filter_args(p)
    p.add_argument("--json", metavar="FILE", help="write the table as JSON")
    p.add_argument("--against", metavar="FILE",
                   help="also compare each row with the same row of this table's JSON "
                        "(paired on the seeds: one UGV against two, say)")  # fmt: skip
    p.add_argument("--plots", metavar="DIR", help="write the figures (Figs. 9-13) of the first run")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")  # fmt: skip


def print_table(res: dict) -> None:
    from rich.console import Console
    from rich.table import Table

    diff = res.get("filter") == "differential"
    what = f", {res['filter']} filter" + ("" if res.get("range_fused", True) else ", no range")
    t = Table(title=f"{res['constellation']}, {res['scenario']}: {res['runs']} runs of "
                    f"{res['duration_s']:g} s (mean of the runs' RMS), filter model "
                    f"{res['filter_model']}{what}")  # fmt: skip
    cols = ["row", "E (m)", "N (m)", "V (m)", "3D (m)", "median 3D", "ANEES [band]",
            "ratio ok", "tails lo/hi", "PDOP gnss", "PDOP aug", "closest (m)",
            "inside (s)"]  # fmt: skip
    for c in cols + (["UGV 3D", "fixed", "wrong"] if diff else []):
        t.add_column(c, justify="right")
    f = lambda v, d=2: "-" if v is None else f"{v:.{d}f}"  # noqa: E731
    pc = lambda v: "-" if v is None else f"{v:.1%}"  # noqa: E731
    for name, s in res["strategies"].items():
        band = s["anees_band"]
        anees = f"{f(s['anees'])} [{band[0]:.2f}, {band[1]:.2f}]" if band else "-"
        t.add_row(name, f(s["rms_e_m"]), f(s["rms_n_m"]), f(s["rms_v_m"]), f(s["rms_3d_m"]),
                  f(s["median_3d_m"]), anees, pc(s["nees_ratio_in_range"]),
                  f"{pc(s['tail_low'])}/{pc(s['tail_high'])}",
                  f(s["pdop_gnss_median"], 1), f(s["pdop_aug_median"], 1),
                  f(s["ugv_min_distance_m"], 1), f(s["keepout_violation_s"], 0),
                  *((f(s.get("rms_3d_ugv_m")), pc(s.get("fix_rate")), pc(s.get("wrong_fix_share")))
                    if diff else ()))  # fmt: skip
    con = Console()
    con.print(t)
    for line in comparison_lines(res):
        con.print(line, highlight=False)
    if res.get("paper"):
        num = "1" if res["constellation"] == "gps" else "2"
        p = Table(title=f"beside the paper's Table {num} (E/N/V RMS, m; 3D = sqrt(E^2+N^2+V^2))")
        for c in ("row", "ours E/N/V", "ours 3D", "paper E/N/V", "paper 3D", "ours/paper"):
            p.add_column(c, justify="right")
        for name, r in res["paper"].items():
            env = "/".join(f(v) for v in r["ours_env_m"])
            p.add_row(name, env, f(r["ours_3d_m"]), "/".join(f"{v:.2f}" for v in r["paper_env_m"]),
                      f"{r['paper_3d_m']:.2f}", f(r["ratio_3d"]))  # fmt: skip
        con.print(p)


def comparison_lines(res: dict) -> list[str]:
    """One line per row and reference: the paired difference of the 3D RMS with its 95 %
    interval, the ratio with its interval, on how many seeds the row is the better."""
    out = []
    groups = list(res.get("comparisons", {}).items())
    groups += [(name, {"against": c}) for name, c in res.get("against", {}).items()]
    for name, c in groups:
        for cmp in c.values():
            if cmp is None:
                continue
            lo, hi = cmp["diff_ci95_m"]
            rlo, rhi = cmp["ratio_ci95"]
            sure = "" if cmp["ci_excludes_0"] else "  (interval includes 0: no difference shown)"
            out.append(
                f"{name} - {cmp['ref']}: {cmp['mean_diff_m']:+.2f} m [{lo:+.2f}, {hi:+.2f}], "
                f"ratio {cmp['ratio']:.2f} [{rlo:.2f}, {rhi:.2f}], better on "
                f"{cmp['better_runs']}/{cmp['n']} seeds{sure}"
            )
    return out
