"""RTKLIB on the simulator's RINEX files (:mod:`coopnav_tools.rtklib_sim`): ``rtklib_open_sky``
and ``rtklib_building`` as the scenarios ship (open sky L1 + L2, the building L1), and each
with the other band set (``rtklib_open_sky_l1``, ``rtklib_building_l1l2``).

Each case simulates ``RUNS`` runs of ``DURATION_S`` from seed ``FIRST_SEED`` on (seeds no
figure was tuned on; the building's first usable skies, median PDOP at most its
``[expect] max_pdop``), writes their RINEX files and runs ``rnx2rtkp``: single point on
each receiver, kinematic and moving-base RTK of the UAV against the UGV.  ``extra`` holds
the pooled figures (:func:`coopnav_tools.rtklib_sim.pool`): SPP 3D RMS per receiver, and per
RTK mode the fix rate after the first minute, the fixed baselines' 3D RMS and largest
error against the true relative vector and the fixes more than 5 cm off -- and the same
figures of our differential filter on the same runs (the events the files were written
from), with the UGV's range (``coopnav_*``) and without it (``coopnav_no_range_*``).
Without ``rnx2rtkp`` (Debian's ``rtklib``) ``extra`` is ``{"rnx2rtkp_missing": 1}``.
Goals (open sky): SPP <= 3 m each, moving-base fix rate >= 90 % with every fix within 5 cm.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

RUNS = 5
FIRST_SEED = 100
DURATION_S = 300.0
MAX_SEEDS = 40


def _case(scenario: str, **overrides):
    def setup():
        from coopnav_tools import rtklib_sim as rtklib
        from sitl_sim.expect import usable
        from sitl_sim.rinex import write_rinex
        from sitl_sim.scenario import load_scenario
        from sitl_sim.world import generate

        def run() -> dict:
            if rtklib.find_rnx2rtkp() is None:
                return {"rnx2rtkp_missing": 1}
            results, seeds = [], []
            with tempfile.TemporaryDirectory(prefix="coopnav-rtklib-") as tmp:
                for seed in range(FIRST_SEED, FIRST_SEED + MAX_SEEDS):
                    sc = load_scenario(scenario, seed=seed, duration_s=DURATION_S, **overrides)
                    d = generate(sc, seed, DURATION_S)
                    if not usable(d, sc.expect.max_pdop):
                        continue
                    out = Path(tmp) / str(seed)
                    out.mkdir()
                    write_rinex(d, out)
                    r = rtklib.evaluate(out, sc)
                    for mode in ("kinematic", "movingbase"):
                        r[mode]["unexplained_max_m"] = rtklib.unexplained_max_m(d, out, mode)
                    for name, use_range in zip(rtklib.OURS, (True, False), strict=True):
                        r[name] = rtklib.coopnav_figures(d, sc, use_range=use_range)
                    results.append(r)
                    seeds.append(seed)
                    if len(results) == RUNS:
                        break
            pooled = rtklib.pool(results)
            pooled["first_seed"], pooled["last_seed"] = seeds[0], seeds[-1]
            return pooled

        return run

    return setup


CASES = {
    "rtklib_open_sky": _case("open-sky"),
    "rtklib_open_sky_l1": _case("open-sky", frequencies="L1"),
    "rtklib_building": _case("building"),
    "rtklib_building_l1l2": _case("building", frequencies="L1+L2"),
    "rtklib_canyon": _case("urban-canyon"),
    "rtklib_canyon_l1l2": _case("urban-canyon", frequencies="L1+L2"),
}
REPEATS = dict.fromkeys(CASES, 1)
