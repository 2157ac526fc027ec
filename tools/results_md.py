"""``docs/results.md`` and the README's results table, written from the experiments' JSON.

``coopnav experiment all --out docs`` writes them after its runs; ``coopnav experiment all
--out docs --from-json`` writes them from the JSON already in ``docs/results`` (no run).
Every figure comes from a file there; nothing here computes a result of its own beyond
the intervals:

* the mean over runs of each run's RMS (the paper's "average RMS of 10 data sets") with its
  95 % bootstrap percentile interval over the runs (``scipy.stats.bootstrap``, seeded): the
  runs are independent seeds; with ten of them the interval is a guide, not a test;
* a median of many samples (Fig. 2's bins) with its distribution-free 95 % interval from
  the order statistics (the binomial's quantiles, ``scipy.stats.binom``: no shape assumed);
* the ANEES with its 95 % chi-square band, as the experiment wrote it.

The README's table sits between :data:`README_BEGIN` and :data:`README_END`; everything
else of the README is left as it is.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from pathlib import Path

CONFIDENCE = 0.95
BOOTSTRAP_RESAMPLES = 9999
BOOTSTRAP_SEED = 0
README_BEGIN = "<!-- results table: written by coopnav experiment all from docs/results -->"
README_END = "<!-- end of the results table -->"
SCENARIO_WORDS = {"building": "building", "urban-canyon": "urban canyon"}
CONSTELLATION_WORDS = {"gps": "GPS", "gnss": "GNSS (GPS, Galileo, GLONASS, BeiDou)"}
ROLE_OF_ROW = {"absent": "absent", "parked": "parked"}  # the others: planned
# rows and roles as files written before the UGV's roles had names call them
OLD_NAMES = {"none": "absent", "uwb": "parked"}
TABLE_FIGURES = (("error_enu", "error E/N/U"), ("pdop", "PDOP"), ("pdop_planned", "PDOP, planned"),
                 ("ugv_path", "UGV path"), ("rms_runs", "RMS per run"))  # fmt: skip


class ResultsError(ValueError):
    """The results folder cannot be rendered (missing, or a file that is not the JSON an
    experiment writes): one line."""


# ----------------------------------------------------------------------------- intervals


def _finite(values) -> list[float]:
    return [float(v) for v in values if v is not None and math.isfinite(float(v))]


def mean_ci(values) -> tuple[float, float, float, int]:
    """Mean of the finite ``values`` and its bootstrap percentile interval over them
    (``scipy.stats.bootstrap``, seeded: the same page every time): ``(mean, lo, hi, n)``;
    lo and hi NaN below two values.  A percentile interval, not Student's: ten runs' RMS
    with one wild seed are far from Gaussian, and an RMS interval must not go below 0."""
    import numpy as np
    from scipy import stats

    x = _finite(values)
    n = len(x)
    if n == 0:
        return math.nan, math.nan, math.nan, 0
    m = sum(x) / n
    if n < 2 or min(x) == max(x):
        return m, math.nan, math.nan, n
    ci = stats.bootstrap((np.asarray(x),), np.mean, confidence_level=CONFIDENCE,
                         n_resamples=BOOTSTRAP_RESAMPLES, method="percentile",
                         rng=np.random.default_rng(BOOTSTRAP_SEED)).confidence_interval  # fmt: skip
    return m, float(ci.low), float(ci.high), n


def median_ci(values) -> tuple[float, float, float, int]:
    """Median of the finite ``values`` and its distribution-free interval from the order
    statistics: ``x_(j) .. x_(k)`` with j, k the binomial(n, 1/2) quantiles, so that the
    interval covers the true median with probability at least :data:`CONFIDENCE`."""
    from scipy import stats

    x = sorted(_finite(values))
    n = len(x)
    if n == 0:
        return math.nan, math.nan, math.nan, 0
    mid = n // 2
    med = x[mid] if n % 2 else (x[mid - 1] + x[mid]) / 2
    alpha = 1.0 - CONFIDENCE
    j = int(stats.binom.ppf(alpha / 2, n, 0.5))  # order statistics, 1-based: j and n - j + 1
    if j < 1:  # too few samples for the confidence: no interval
        return med, math.nan, math.nan, n
    return med, x[j - 1], x[n - j], n


def fmt_ci(ci: tuple[float, float, float, int], digits: int = 2) -> str:
    """``12.53 [8.10, 16.96]`` (the interval in brackets; "no value", or the value alone
    when there is no interval)."""
    m, lo, hi, _ = ci
    if not math.isfinite(m):
        return "no value"
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return f"{m:.{digits}f}"
    return f"{m:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def _num(v, digits: int = 2, unit: str = "") -> str:
    if v is None or not math.isfinite(float(v)):
        return "no value"
    return f"{float(v):.{digits}f}{unit}"


def _pct(v) -> str:
    return "no value" if v is None else f"{100 * float(v):.1f} %"


def _md_table(head: Sequence[str], rows: Sequence[Sequence[str]], right_from: int = 1) -> list[str]:
    align = ["---" if i < right_from else "---:" for i in range(len(head))]
    return [f"| {' | '.join(head)} |", f"| {' | '.join(align)} |",
            *(f"| {' | '.join(r)} |" for r in rows)]  # fmt: skip


# ----------------------------------------------------------------------------- the tables


def _row_name(name: str) -> str:
    return OLD_NAMES.get(name, name)


def _per_run(s: dict, key: str) -> list:
    return [p.get(key) for p in s.get("per_run", [])]


def _anees(s: dict) -> str:
    band = s.get("anees_band")
    if s.get("anees") is None or not band:
        return "not written"
    return f"{s['anees']:.2f} [{band[0]:.2f}, {band[1]:.2f}]"


def table_section(res: dict, img_dir: str | None, name: str) -> list[str]:
    """One Monte Carlo table (``table_<constellation>_<scenario>.json``)."""
    c, sc = res["constellation"], res["scenario"]
    model = res.get("filter_model")
    out = [f"### {CONSTELLATION_WORDS.get(c, c)}, {SCENARIO_WORDS.get(sc, sc)}", "",
           f"{res['runs']} runs of {res['duration_s']:g} s each"
           + (f", filter model `{model}`" if model else "")
           + ".  RMS in metres: the mean over the runs of each run's RMS, with its 95 % "
             "interval over the runs; the median 3D error over every compared epoch.", ""]  # fmt: skip
    head = ["row", "UGV", "E RMS", "N RMS", "V RMS", "3D RMS", "median 3D", "ANEES [95 % band]",
            "PDOP GNSS", "PDOP with UWB", "UWB ranges used"]  # fmt: skip
    rows = []
    for row, s in res["strategies"].items():
        row = _row_name(row)
        rows.append([
            f"`{row}`", s.get("ugv_role", ROLE_OF_ROW.get(row, "planned")),
            *(fmt_ci(mean_ci(_per_run(s, k))) for k in ("rms_e_m", "rms_n_m", "rms_v_m", "rms_3d_m")),
            _num(s.get("median_3d_m")), _anees(s), _num(s.get("pdop_gnss_median")),
            _num(s.get("pdop_aug_median")), str(s.get("uwb_used", 0)),
        ])  # fmt: skip
    out += _md_table(head, rows, right_from=2)
    if img_dir is not None:
        figs = [(f"img/{name}_{f}.png", words) for f, words in TABLE_FIGURES
                if os.path.isfile(os.path.join(img_dir, f"{name}_{f}.png"))]  # fmt: skip
        if figs:
            out += ["", "Figures: " + ", ".join(f"[{w}]({p})" for p, w in figs) + "."]
    return out + [""]


def uwb_gain_section(res: dict) -> list[str]:
    """``uwb_gain.json``: the UAV's 3D RMS with the UGV absent and parked."""
    seeds = res.get("seeds", [])
    out = ["## What the UWB range buys (`coopnav experiment uwb-gain`)", "",
           f"GPS, seeds {seeds[0]}-{seeds[-1]} ({len(seeds)} runs) of {res['duration_s']:g} s; "
           "the UGV absent (no range) or parked (its range fused).  Pooled 3D RMS over the "
           "epochs both runs of a seed have a solution; the mean of the runs' own RMS with "
           "its 95 % interval over the runs.", ""] if seeds else []  # fmt: skip
    head = ["scenario", "UGV", "pooled 3D RMS (m)", "mean run 3D RMS (m)", "availability",
            "ANEES [95 % band]", "parked / absent"]  # fmt: skip
    rows = []
    for sc, r in res["scenarios"].items():
        for role in ("absent", "parked"):
            old = next(k for k, v in OLD_NAMES.items() if v == role)
            s = r.get(role, r.get(old, {}))
            runs = [
                p.get(f"rms_3d_{role}_m", p.get(f"rms_3d_{old}_m")) for p in r.get("per_run", [])
            ]
            rows.append([SCENARIO_WORDS.get(sc, sc), role, _num(s.get("rms_3d_m")),
                         fmt_ci(mean_ci(runs)), _pct(s.get("availability")), _anees(s),
                         _num(r.get("ratio")) if role == "parked" else ""])  # fmt: skip
    return out + _md_table(head, rows, right_from=2) + [""]


def fig2_section(res: dict) -> list[str]:
    """``fig2_pdop_reduction.json``: the PDOP cut by one ranging source, binned."""
    cfg = res.get("config", {})
    samples = res.get("samples", [])
    out = ["## One ranging source's PDOP cut (`coopnav experiment pdop-reduction`)", "",
           f"{res['runs']} geometries ({res.get('skipped', 0)} skipped: fewer than four "
           f"satellites), {cfg.get('constellation', '')}, mask {cfg.get('mask', '')}, the "
           "source anywhere on the grid around the UAV.  Per bin of GNSS-only PDOP: the "
           "median cut by the best- and the worst-placed source, with the median's 95 % "
           "interval from the order statistics.", "",
           "![PDOP reduction](img/fig2_pdop_reduction.png)", ""]  # fmt: skip
    head = ["GNSS PDOP", "geometries", "best source: median cut %", "worst source: median cut %"]
    rows = []
    for b in res["binned"]:
        lo, hi = b["pdop_lo"], b["pdop_hi"]
        inside = [
            x for x in samples if x["pdop_gnss"] >= lo and (hi is None or x["pdop_gnss"] < hi)
        ]
        rng = f"{lo:g}-{hi:g}" if hi is not None else f"{lo:g} and over"
        rows.append([rng, str(b["n"]),
                     fmt_ci(median_ci([x["max_reduction_pct"] for x in inside]), 1),
                     fmt_ci(median_ci([x["min_reduction_pct"] for x in inside]), 1)])  # fmt: skip
    return out + _md_table(head, rows) + [""]


def indoor_section(res: dict) -> list[str]:
    """``uwb_indoor.json``: one real data set (one run: no interval)."""
    out = ["## Real indoor UWB data (`coopnav experiment uwb-indoor`)", "",
           f"{res.get('data', 'the indoor data set')}: {res['ranges']} ranges over "
           f"{res['duration_s']:.0f} s, one data set (no interval).", "",
           "![indoor UWB](img/uwb_indoor.png)", ""]  # fmt: skip
    rows = [["the navigator's range update", _num(res.get("rms_2d_m"), 2, " m"),
             _num(res.get("max_2d_m"), 2, " m")],
            ["the textbook EKF (no curvature state)", _num(res.get("ekf_rms_2d_m"), 2, " m"), ""],
            ["snapshot trilateration of each cycle", _num(res.get("trilateration_rms_2d_m"), 2, " m"), ""]]  # fmt: skip
    out += _md_table(["solution", "2D RMS", "2D max"], rows)
    return out + ["", f"{res.get('uwb_used', 0)} ranges used, {res.get('uwb_rejected', 0)} "
                  f"rejected by the gate; 2-DOF NEES inside its 99 % bound on "
                  f"{_pct(res.get('nees_2dof_in_99pc'))} of the epochs.", ""]  # fmt: skip


# ----------------------------------------------------------------------------- documents


def _load(path: Path) -> dict:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ResultsError(f"cannot read {path}: {exc}") from None


def _tables(results: Path) -> list[tuple[str, dict]]:
    return [(p.stem, _load(p)) for p in sorted(results.glob("table_*.json"))]


def render(out_dir: str) -> str:
    """The text of ``OUT/results.md`` from ``OUT/results/*.json`` (images in ``OUT/img``)."""
    results, img = Path(out_dir, "results"), os.path.join(out_dir, "img")
    if not results.is_dir():
        raise ResultsError(f"no results folder {results} (run coopnav experiment all first)")
    lines = ["# Results", "",
             "Written by `coopnav experiment all --out docs` from the JSON in "
             "`docs/results/` (`--from-json` rewrites this page from the JSON alone).  The "
             "rows: `absent` (no UGV), `parked` (a UGV that never moves, ranging), and the "
             "planner's strategies `greedy`, `regional` and `feasible` moving it.", ""]  # fmt: skip
    tables = _tables(results)
    try:
        if tables:
            lines += ["## The UGV strategies in closed loop (`coopnav experiment table`)", ""]
            for name, res in tables:
                lines += table_section(res, img, name)
        for file, section in (("uwb_gain.json", uwb_gain_section),
                              ("fig2_pdop_reduction.json", fig2_section),
                              ("uwb_indoor.json", indoor_section)):  # fmt: skip
            if (results / file).is_file():
                lines += section(_load(results / file))
        if (results / "all.json").is_file():
            a = _load(results / "all.json")
            lines += ["## How they were made", "",
                      f"Seed {a.get('seed')}, {a.get('runs')} runs of "
                      f"{a.get('duration_s'):g} s per table, {a.get('workers') or 'dask'} "
                      f"workers; {a.get('total_s', 0) / 60:.0f} min in all.", ""]  # fmt: skip
    except (KeyError, TypeError, IndexError, StopIteration) as exc:
        raise ResultsError(f"{results}: not the JSON an experiment writes ({exc!r})") from None
    return "\n".join(lines).rstrip("\n") + "\n"


def readme_table(out_dir: str) -> str:
    """The README's one table: the 3D RMS of every row, GPS, in both scenarios."""
    results = Path(out_dir, "results")
    got = {res["scenario"]: res for _, res in _tables(results) if res["constellation"] == "gps"}
    if not got:
        raise ResultsError(f"no GPS table in {results} (coopnav experiment all writes them)")
    scen = [s for s in ("building", "urban-canyon") if s in got] + sorted(
        set(got) - set(SCENARIO_WORDS)
    )
    first = got[scen[0]]
    head = ["row", *(f"3D RMS, {SCENARIO_WORDS.get(s, s)} (m)" for s in scen)]
    rows = []
    for row in first["strategies"]:
        cells = [
            fmt_ci(mean_ci(_per_run(got[s]["strategies"].get(row, {}), "rms_3d_m"))) for s in scen
        ]
        rows.append([f"`{_row_name(row)}`", *cells])
    note = (f"GPS, {first['runs']} runs of {first['duration_s']:g} s per cell: the mean of "
            "the runs' 3D RMS with its 95 % interval.  Every table: [docs/results.md]"
            "(docs/results.md).")  # fmt: skip
    return "\n".join([README_BEGIN, *_md_table(head, rows), "", note, README_END])


def refresh_readme(readme: str, table: str) -> bool:
    """Put ``table`` between the README's markers; False when it has none (left alone)."""
    text = Path(readme).read_text(encoding="utf-8")
    a, b = text.find(README_BEGIN), text.find(README_END)
    if a < 0 or b < a:
        return False
    new = text[:a] + table + text[b + len(README_END) :]
    if new != text:
        Path(readme).write_text(new, encoding="utf-8")
    return True


def write(out_dir: str, readme: str | None) -> list[str]:
    """Write ``OUT/results.md`` and refresh the README's table (``readme``, when it has
    the markers); the paths written or refreshed."""
    text = render(out_dir)
    path = os.path.join(out_dir, "results.md")
    Path(path).write_text(text, encoding="utf-8")
    done = [path]
    if (
        readme is not None
        and os.path.isfile(readme)
        and refresh_readme(readme, readme_table(out_dir))
    ):
        done.append(readme)
    return done
