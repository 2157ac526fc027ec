"""The UWB study as a benchmark case: ``uwb_gain``.

Building and urban canyon, seeds 0-9, 300 s, GPS, UGV parked, with and without UWB, two
worker processes (:mod:`coopnav_tools.uwb_gain`); the wall time is the case's time and the
accuracy figures go to ``extra``: 3D RMS with/without over common epochs and the ratio,
the two-sided consistency (ANEES in its band, the tails, nees_ratio), availability, ranges used/rejected."""

from __future__ import annotations


def _uwb_gain():
    from coopnav_tools.uwb_gain import run_uwb_gain

    def run():
        res = run_uwb_gain(range(10), 300.0, workers=2)
        out = {}
        for name, r in res["scenarios"].items():
            key = name.replace("-", "_")
            out[f"{key}_rms_3d_absent_m"] = r["absent"]["rms_3d_m"]
            out[f"{key}_rms_3d_parked_m"] = r["parked"]["rms_3d_m"]
            out[f"{key}_ratio"] = r["ratio"]
            for k in ("anees", "anees_inside", "tail_low", "tail_high", "nees_ratio_in_range"):
                out[f"{key}_{k}_parked"] = r["parked"][k]
            out[f"{key}_availability_parked"] = r["parked"]["availability"]
            out[f"{key}_first_epoch_max_parked"] = r["parked"]["first_epoch_max"]
            out[f"{key}_uwb_used"] = r["parked"]["uwb_used"]
            out[f"{key}_uwb_rejected"] = r["parked"]["uwb_rejected"]
        return out

    return run


CASES = {"uwb_gain": _uwb_gain}
REPEATS = {"uwb_gain": 1}
