"""The closed-loop table as a benchmark case: ``experiment_table_10runs``.

10 runs x 5 strategies (none, parked, greedy, regional, feasible) x 300 s, GPS, building,
two local worker processes (:func:`coopnav_tools.table.run_table`); the goal is <= 60 s
wall, so that 1,000 runs (100 times the paper's study) fit in under two hours on a 2-core
machine.  ``extra`` holds the runs per core-minute and each strategy's 3D RMS (mean of
the runs'), so a speed-up that changes the numbers shows."""

from __future__ import annotations

import os
import time

WORKERS = 2


def _table_10runs():
    from coopnav_tools.table import TableConfig, run_table

    cfg = TableConfig("gps", "building", 10, 0, 300.0)

    def run():
        t0 = time.perf_counter()
        res, _ = run_table(cfg, workers=WORKERS)
        wall = time.perf_counter() - t0
        n = cfg.runs * len(cfg.strategies)
        cores = min(WORKERS, os.cpu_count() or 1)
        out = {"runs": n, "wall_s": wall, "runs_per_core_minute": n / (wall * cores / 60.0)}
        for name, s in res["strategies"].items():
            out[f"rms_3d_{name}_m"] = s["rms_3d_m"]
        return out

    return run


CASES = {"experiment_table_10runs": _table_10runs}
REPEATS = {"experiment_table_10runs": 1}
