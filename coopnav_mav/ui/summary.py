"""A run's summary (``run_summary``'s JSON) as words: the one result line that
``coopnav run``, ``coopnav demo`` and ``coopnav replay`` print at the end.

Every figure says what it was taken over: the RMS beside the share of epochs that had a
solution, each median PDOP beside the share of epochs without a fix (an infinite PDOP: fewer
than four satellites), and a missing figure is said in words ("no truth", "no fix", "no
solution") rather than as "n/a".  Pure: a dict in, a string out.
"""

from __future__ import annotations

from collections.abc import Mapping


def pct(x: float | None) -> str:
    """A share (0..1) in percent, rounded for reading ("unknown" for None)."""
    if x is None:
        return "unknown"
    v = 100.0 * x
    return f"{v:.0f} %" if v >= 10 or v == 0 else f"{v:.1f} %"


def availability(s: Mapping) -> str:
    """``"240 of 240 epochs with a solution (100 %)"``."""
    n, k = s.get("epochs"), s.get("epochs_with_solution")
    if n is None or k is None:
        return "epochs unknown"
    if not n:
        return "no epoch"
    return f"{k} of {n} epochs with a solution ({pct(s.get('availability'))})"


def rms_words(s: Mapping) -> str:
    """The 3D RMS (and E/N/U) with what it is taken over, or why there is none."""
    rms, enu = s.get("rms_3d_m"), s.get("rms_enu_m")
    if rms is None:
        why = "no solution" if not s.get("epochs_with_solution") else "no truth to score"
        return f"3D RMS: {why}"
    parts = f" (E/N/U {'/'.join(f'{v:.2f}' for v in enu)})" if enu else ""
    return f"3D RMS {rms:.2f} m{parts}"


def pdop_words(median: float | None, no_fix: float | None) -> str:
    """A median PDOP and its share of epochs without a fix: ``"3.52"``,
    ``"no fix (no fix on 83 % of epochs)"``, ``"4.10 (no fix on 12 % of epochs)"``."""
    if no_fix is None:
        return "no epoch"
    if median is None:
        return f"no fix (no fix on {pct(no_fix)} of epochs)"
    return f"{median:.2f}" + (f" (no fix on {pct(no_fix)} of epochs)" if no_fix > 0 else "")


def summary_line(s: Mapping) -> str:
    """The run in one line of words (``s``: ``run_summary``'s dict; missing keys are
    said so, not guessed)."""
    strategy = s.get("strategy") or "none"
    path = s.get("ugv_path_m")
    return (
        f"{availability(s)} over {s.get('duration_s', 0.0):.0f} s, strategy {strategy}; "
        f"{rms_words(s)}; median PDOP GNSS alone "
        f"{pdop_words(s.get('pdop_gnss_median'), s.get('pdop_gnss_no_fix'))}, with UWB "
        f"{pdop_words(s.get('pdop_aug_median'), s.get('pdop_aug_no_fix'))}; "
        f"UWB ranges used {s.get('uwb_used', 0)}, rejected {s.get('uwb_rejected', 0)}; "
        f"UGV path {'unknown' if path is None else f'{path:.1f} m'}"
    )
