"""The report of a run: matplotlib PNGs from :class:`~coopnav_mav.core.runrecord.RunRecord`
arrays, after the paper's figures (Sivaneri & Gross, Figs. 8-13), and the summary JSON.

Every ``plot_*`` is a pure function from records to one PNG file of exactly ``size_px``
pixels (Agg, no pyplot state).  Those drawing several runs take ``runs``: one record, or
``[(label, record), ...]`` to compare strategies on the same axes as the paper does.  A
figure with nothing to draw raises :class:`NoData` saying what is missing.

=====================  ==========================================================  =========
file                   content                                                     paper
=====================  ==========================================================  =========
``error_enu.png``      solution minus truth, E/N/U against time, with +-3 sigma     Figs. 9-10
``pdop.png``           GNSS-only against UWB-augmented PDOP over time              Figs. 12-13
``ugv_path.png``       the UGV's path (start ``*``, end ``x``), its waypoints, the  Figs. 8, 11
                       keep-out circle around the UAV, the UAV's track
``sky.png``            the UAV's satellites over the run, with the sky mask        Fig. 8
``uwb.png``            UWB residuals and test ratios against time (gate at 1)      --
``summary.json``       :func:`~coopnav_mav.core.runrecord.run_summary`             --
=====================  ==========================================================  =========

Time axes are seconds since the first epoch of the first run.  The axes are robust: a few
wild values (a first epoch's PDOP near 3000, one -13 m UWB residual as the filter starts)
do not set the scale; they are drawn as triangles on the axis edge and counted in the
legend.  Epochs at which GNSS alone has no fix (an infinite PDOP: fewer than four
satellites) are shaded, never left out; legends round their numbers; the UAV's track
starts at its first solution, marked with that solution's sigma, beside its truth when the
run has one.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from coopnav_mav.core.enums import NavHealth
from coopnav_mav.core.runrecord import RunRecord

from .outputs import make_dir, save_figure, write_json

SIZE_PX = (1200, 900)
"""Width and height of every figure, pixels."""
DPI = 100
COLOURS = ("tab:blue", "tab:green", "tab:red", "tab:purple", "tab:orange", "tab:brown")
AXES = ("East", "North", "Up")

Runs = RunRecord | Sequence[tuple[str, RunRecord]]


class NoData(Exception):
    """The records hold nothing this figure draws (the message says what is missing)."""


def _runs(runs: Runs) -> list[tuple[str, RunRecord]]:
    out = [("", runs)] if isinstance(runs, RunRecord) else list(runs)
    if not out:
        raise NoData("no run to draw")
    return out


def _label(label: str, rec: RunRecord) -> str:
    return label or rec.strategy or "run"


def _figure(size_px: tuple[int, int]):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(size_px[0] / DPI, size_px[1] / DPI), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path: str) -> None:
    save_figure(fig, path, dpi=DPI)


def robust_range(
    values: np.ndarray,
    q: tuple[float, float] = (1.0, 99.0),
    pad: float = 0.15,
    floor: float | None = None,
) -> tuple[float, float]:
    """Axis limits holding the ``q`` percentiles of the finite ``values`` with ``pad`` of
    their span on each side (``floor``: the lower limit at least this); a wild value or
    two outside them is drawn on the edge (:func:`edge_marks`), not allowed to squash the
    rest.  (0, 1) without finite values."""
    x = np.asarray(values, dtype=float).ravel()
    x = x[np.isfinite(x)]
    if not x.size:
        return 0.0, 1.0
    lo, hi = (float(v) for v in np.percentile(x, q))
    span = hi - lo if hi > lo else max(abs(hi), 1.0)
    lo, hi = lo - pad * span, hi + pad * span
    if floor is not None:
        lo = max(lo, floor)
    return lo, hi


def edge_marks(ax, t: np.ndarray, y: np.ndarray, lo: float, hi: float, colour: str) -> int:
    """Values of ``y`` outside ``[lo, hi]`` as triangles on the axis edge; how many."""
    y = np.asarray(y, dtype=float)
    above, below = np.isfinite(y) & (y > hi), np.isfinite(y) & (y < lo)
    if above.any():
        ax.plot(t[above], np.full(above.sum(), hi), "^", c=colour, ms=7, clip_on=False)
    if below.any():
        ax.plot(t[below], np.full(below.sum(), lo), "v", c=colour, ms=7, clip_on=False)
    return int(above.sum() + below.sum())


def no_fix_spans(t: np.ndarray, pdop: np.ndarray) -> list[tuple[float, float]]:
    """The stretches ``(t_first, t_last)`` of epochs whose PDOP is infinite (no fix), each
    widened by half an epoch on both sides so that one epoch shows."""
    bad = np.isinf(np.asarray(pdop, dtype=float))
    if not bad.any():
        return []
    half = 0.5 * float(np.median(np.diff(t))) if len(t) > 1 else 0.5
    edges = np.flatnonzero(np.diff(np.r_[0, bad.astype(int), 0]))
    return [
        (float(t[a]) - half, float(t[b - 1]) + half)
        for a, b in zip(edges[::2], edges[1::2], strict=True)
    ]


def _off(n: int) -> str:
    return f", {n} off the scale" if n else ""


def _t0(runs: list[tuple[str, RunRecord]]) -> float:
    starts = [r.t_gps_s[0] for _, r in runs if r.n_epochs]
    if not starts:
        raise NoData("no epoch (no navigation solution)")
    return float(starts[0])


# ----------------------------------------------------------------------------- figures


def plot_position_error(runs: Runs, path: str, *, size_px: tuple[int, int] = SIZE_PX) -> None:
    """E/N/U error (solution minus truth) against time with the filter's +-3 sigma, on
    robust axes (the first epochs' large errors and sigmas drawn on the edge)."""
    rr = _runs(runs)
    if not any(r.has_truth for _, r in rr):
        raise NoData("no truth (COOPNAV_TRUTH): position errors need it")
    t0 = _t0(rr)
    fig = _figure(size_px)
    axs = fig.subplots(3, 1, sharex=True)
    for i, ax in enumerate(axs):
        both = np.concatenate(
            [np.r_[r.error_enu_m[:, i], 3.0 * r.sigma_enu_m[:, i]] for _, r in rr]
        )
        lim = max(abs(v) for v in robust_range(np.r_[both, -both], (2.0, 98.0), pad=0.1))
        for k, (label, r) in enumerate(rr):
            c = COLOURS[k % len(COLOURS)]
            t = r.t_gps_s - t0
            err, sig = r.error_enu_m[:, i], 3.0 * r.sigma_enu_m[:, i]
            ok = np.isfinite(err)
            rms = float(np.sqrt(np.mean(err[ok] ** 2))) if ok.any() else float("nan")
            n = edge_marks(ax, t, err, -lim, lim, c)
            ax.plot(t, err, c=c, lw=1.0, label=f"{_label(label, r)} (RMS {rms:.2f} m{_off(n)})")
            ax.plot(t, sig, c=c, lw=0.8, ls="--", alpha=0.7)
            ax.plot(t, -sig, c=c, lw=0.8, ls="--", alpha=0.7)
        ax.set_ylim(-lim, lim)
        ax.set_ylabel(f"{AXES[i]} error (m)")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    axs[-1].set_xlabel("time (s)")
    axs[0].set_title("UAV position error, with the filter's 3-sigma (dashed)")
    _save(fig, path)


PDOP_FLOOR = 1.0  # no PDOP is below 1
PDOP_TOP_MIN = 10.0  # the PDOP axis reaches at least this far


def plot_pdop(runs: Runs, path: str, *, size_px: tuple[int, int] = SIZE_PX) -> None:
    """GNSS-only PDOP (dashed) and UWB-augmented PDOP (solid) over time, per run, on a
    logarithmic axis up to the 98th percentile (wilder values on its edge); the epochs
    without a GNSS-only fix shaded."""
    rr = _runs(runs)
    t0 = _t0(rr)
    allp = np.concatenate([np.r_[r.pdop_gnss, r.pdop_aug] for _, r in rr])
    fin = allp[np.isfinite(allp) & (allp > 0)]
    if not fin.size and not np.isinf(allp).any():
        raise NoData("no PDOP (no epoch had a satellite geometry)")
    top = max(PDOP_TOP_MIN, 1.5 * float(np.percentile(fin, 98))) if fin.size else PDOP_TOP_MIN
    fig = _figure(size_px)
    ax = fig.subplots()
    shaded = False
    for k, (label, r) in enumerate(rr):
        c = COLOURS[k % len(COLOURS)]
        t = r.t_gps_s - t0
        name = _label(label, r)
        for a, b in no_fix_spans(t, r.pdop_gnss):
            ax.axvspan(a, b, color=c, alpha=0.12, lw=0,
                       label=None if shaded else "GNSS alone: no fix")  # fmt: skip
            shaded = True
        nofix = float(np.mean(np.isinf(r.pdop_gnss))) if r.n_epochs else 0.0
        n = edge_marks(ax, t, r.pdop_gnss, PDOP_FLOOR, top, c)
        ax.plot(t, np.where(np.isinf(r.pdop_gnss), np.nan, r.pdop_gnss), c=c, ls="--", lw=1.0,
                label=f"{name}: GNSS only (no fix on {100 * nofix:.0f} % of epochs{_off(n)})")  # fmt: skip
        if np.isfinite(r.pdop_aug).any():
            n = edge_marks(ax, t, r.pdop_aug, PDOP_FLOOR, top, c)
            ax.plot(t, r.pdop_aug, c=c, lw=1.4, label=f"{name}: UWB-augmented{_off(n)}")
    ax.set_yscale("log")
    ax.set_ylim(PDOP_FLOOR * 0.95, top)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("PDOP")
    ax.set_title("PDOP, GNSS only and with the UGV's UWB range")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    _save(fig, path)


def plot_ugv_path(runs: Runs, path: str, *, size_px: tuple[int, int] = SIZE_PX) -> None:
    """Top-down E/N: each run's UGV path (start ``*``, end ``x``) and waypoints, the UAV's
    estimated track from its first solution (marked ``o`` with its sigma) and its true
    track when the run has it, its final position, and the keep-out circle around it (the
    paper's Fig. 11)."""
    import matplotlib.patches as mpatches

    rr = _runs(runs)
    if not any(np.isfinite(r.ugv_pos_enu_m).all(axis=1).any() for _, r in rr):
        raise NoData("no UGV position (VehicleState / GLOBAL_POSITION_INT from system 2)")
    fig = _figure(size_px)
    ax = fig.subplots()
    for k, (label, r) in enumerate(rr):
        c = COLOURS[k % len(COLOURS)]
        name = _label(label, r)
        ugv = r.ugv_pos_enu_m[np.isfinite(r.ugv_pos_enu_m).all(axis=1)]
        if len(ugv):
            ax.plot(ugv[:, 0], ugv[:, 1], c=c, lw=1.5, label=f"UGV path, {name}")
            ax.plot(*ugv[0, :2], "*", c=c, ms=14, mec="k")
            ax.plot(*ugv[-1, :2], "x", c=c, ms=12, mew=2.5)
        wp = r.ugv_goto_enu_m[np.isfinite(r.ugv_goto_enu_m).all(axis=1)]
        if len(wp):
            ax.plot(wp[:, 0], wp[:, 1], ".", c=c, ms=3, alpha=0.5, label=f"waypoints, {name}")
        truth = r.truth_pos_enu_m[np.isfinite(r.truth_pos_enu_m).all(axis=1)]
        if len(truth):
            ax.plot(truth[:, 0], truth[:, 1], c="k", lw=1.2, alpha=0.6, label=f"UAV truth, {name}")
        ok = np.isfinite(r.pos_enu_m).all(axis=1)
        uav = r.pos_enu_m[ok]
        if len(uav):
            sig0 = float(np.sqrt(np.sum(r.sigma_enu_m[ok][0, :2] ** 2)))
            ax.plot(uav[:, 0], uav[:, 1], c="0.4", lw=0.8, ls=":", label=f"UAV estimate, {name}")
            ax.plot(*uav[0, :2], "o", c="0.4", ms=8, mfc="none",
                    label=f"first solution, {name} (horizontal 1σ {sig0:.0f} m)")  # fmt: skip
            ax.plot(*uav[-1, :2], "^", c="k", ms=10, label=f"UAV at the end, {name}")
            radius = r.keepout_radius_m[np.isfinite(r.keepout_radius_m)]
            if radius.size and radius[-1] > 0:
                ax.add_patch(
                    mpatches.Circle(
                        tuple(uav[-1, :2]), radius[-1], fill=False, ls="--", ec=c,
                        label=f"keep-out at the end, {radius[-1]:.0f} m, {name}",
                    )
                )  # fmt: skip
    ax.plot([], [], "k*", ms=10, label="start")
    ax.plot([], [], "kx", ms=10, label="end")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_title("The UGV's path, the UAV and the keep-out circle")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    _save(fig, path)


def plot_sky(record: RunRecord, path: str, *, size_px: tuple[int, int] = SIZE_PX) -> None:
    """The UAV's satellites over the run (one track each, its id at its last point, C/N0
    in colour), with the sky mask shaded when the run knows it."""
    from coopnav_mav.ui.skyplot import sky_axes

    el = record.sat_el_rad
    if not el.size or not np.isfinite(el).any():
        raise NoData("no satellite of the UAV (no GnssEpoch with a solution)")
    fig = _figure(size_px)
    ax = sky_axes(fig, (1, 1, 1), record.mask)
    zen = 90.0 - np.degrees(el)
    az = record.sat_az_rad
    cn0 = record.sat_cn0_dbhz
    finite_cn0 = cn0[np.isfinite(cn0)]
    lo, hi = (finite_cn0.min(), finite_cn0.max()) if finite_cn0.size else (0.0, 1.0)
    sc = None
    for j, sid in enumerate(record.sat_ids):
        ok = np.isfinite(zen[:, j]) & np.isfinite(az[:, j])
        if not ok.any():
            continue
        ax.plot(az[ok, j], zen[ok, j], c="0.6", lw=0.6)
        sc = ax.scatter(
            az[ok, j], zen[ok, j], c=cn0[ok, j], s=6, cmap="viridis", vmin=lo, vmax=hi, zorder=3
        )
        last = np.flatnonzero(ok)[-1]
        ax.annotate(sid, (az[last, j], zen[last, j]), fontsize=8, xytext=(3, 3),
                    textcoords="offset points")  # fmt: skip
    if sc is not None and finite_cn0.size:
        fig.colorbar(sc, ax=ax, label="C/N0 (dB-Hz)", shrink=0.7)
    title = "The UAV's satellites over the run"
    ax.set_title(title + (f" (mask: {record.mask.name})" if record.mask is not None else ""))
    if record.mask is not None:
        ax.legend(loc="lower left", fontsize=8, bbox_to_anchor=(-0.1, -0.08))
    _save(fig, path)


def plot_uwb(runs: Runs, path: str, *, size_px: tuple[int, int] = SIZE_PX) -> None:
    """UWB innovation (residual, m) and test ratio against time; fused ranges as dots,
    rejected ones as crosses; the gate (test ratio 1) as a line; robust axes (a start's
    wild residual on the edge)."""
    rr = _runs(runs)
    if not any(np.isfinite(r.uwb_residual_m).any() for _, r in rr):
        raise NoData("no UWB range was tested (no RANGING_BEACON fused or gated)")
    t0 = _t0(rr)
    fig = _figure(size_px)
    ax_r, ax_t = fig.subplots(2, 1, sharex=True)
    res_lim = robust_range(np.concatenate([r.uwb_residual_m for _, r in rr]))
    ratio_top = max(1.2, robust_range(np.concatenate([r.uwb_test_ratio for _, r in rr]))[1])
    for k, (label, r) in enumerate(rr):
        c = COLOURS[k % len(COLOURS)]
        t = r.t_gps_s - t0
        rejected = (r.health & NavHealth.UWB_REJECTED) != 0
        name = _label(label, r)
        for sel, marker, what in ((~rejected, ".", "fused"), (rejected, "x", "rejected")):
            if sel.any() and np.isfinite(r.uwb_residual_m[sel]).any():
                n = edge_marks(ax_r, t[sel], r.uwb_residual_m[sel], *res_lim, c)
                ax_r.plot(t[sel], r.uwb_residual_m[sel], marker, c=c, ms=5,
                          label=f"{name} {what}{_off(n)}")  # fmt: skip
                n = edge_marks(ax_t, t[sel], r.uwb_test_ratio[sel], 0.0, ratio_top, c)
                ax_t.plot(t[sel], r.uwb_test_ratio[sel], marker, c=c, ms=5,
                          label=f"{name} {what}{_off(n)}")  # fmt: skip
    ax_t.axhline(1.0, c="k", lw=1.0, ls="--", label="gate")
    ax_r.set_ylim(*res_lim)
    ax_t.set_ylim(0.0, ratio_top)
    ax_r.set_ylabel("UWB residual (m)")
    ax_t.set_ylabel("UWB test ratio")
    ax_t.set_xlabel("time (s)")
    ax_r.set_title("UWB range innovations")
    for ax in (ax_r, ax_t):
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    _save(fig, path)


# ------------------------------------------------------------------------------ report

FIGURES = {
    "error_enu.png": plot_position_error,
    "pdop.png": plot_pdop,
    "ugv_path.png": plot_ugv_path,
    "sky.png": lambda runs, path, **kw: plot_sky(_runs(runs)[0][1], path, **kw),
    "uwb.png": plot_uwb,
}


@dataclass(frozen=True, slots=True)
class ReportFiles:
    """What :func:`write_report` wrote (paths) and skipped (file name -> why)."""

    written: tuple[str, ...] = ()
    skipped: dict[str, str] = field(default_factory=dict)


def write_report(
    runs: Runs,
    out_dir: str,
    *,
    summary: dict | None = None,
    size_px: tuple[int, int] = SIZE_PX,
) -> ReportFiles:
    """Every figure of :data:`FIGURES` that has data into ``out_dir`` (created), and
    ``summary.json`` when a summary is given (:class:`~tools.outputs.OutputError` if the
    directory cannot be written)."""
    make_dir(out_dir)
    written: list[str] = []
    skipped: dict[str, str] = {}
    for name, plot in FIGURES.items():
        path = os.path.join(out_dir, name)
        try:
            plot(runs, path, size_px=size_px)
        except NoData as why:
            skipped[name] = str(why)
            continue
        written.append(path)
    if summary is not None:
        path = os.path.join(out_dir, "summary.json")
        write_json(path, summary)
        written.append(path)
    return ReportFiles(tuple(written), skipped)
