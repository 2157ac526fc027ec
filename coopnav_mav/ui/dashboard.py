"""The live dashboard as a pure view: ``render(view) -> rich renderable``.

No I/O, no clock, no state: the same :class:`~coopnav_mav.ui.view.DashboardView` always
gives the same renderable, so it is tested on a recording ``Console`` (rich's own style)
and drawn at a bounded rate by :class:`coopnav_mav.ui.live.LiveDashboard`.

Sections (panel titles): "Status" (the UTC time of the data, flight and wall time, the
strategy, the status line, the filter's health in words), "UAV estimate" (3D error and
sigma, E/N/U), "PDOP" (GNSS alone and with the UWB range, with their history on a clipped
logarithmic scale where an epoch without a fix is drawn as such), "UWB", "UGV", "Links",
"Satellites" and "Map" (top-down ENU, north up).  The arrangement follows the console's
size (:func:`layout_for`):

* ``compact`` (below :data:`ROOMY_WIDTH` x :data:`ROOMY_HEIGHT`, e.g. 80 x 24): the
  essentials in two columns, the satellites folded to one line, no map;
* ``roomy`` (e.g. 120 x 40): the estimate panels and the satellites' table on the left,
  the map and the links on the right;
* ``wide`` (from :data:`WIDE_WIDTH` x :data:`WIDE_HEIGHT`, e.g. 200 x 50): three columns,
  a larger map and every satellite.

Colour marks health, and every warning is also a word, so the view reads with
``color_system=None``; the words are calm ("few satellites", "inside the keep-out by 3 m"),
and a value not known yet says "unknown" or "—".

Panels of styled ``Text``: the small tables are fixed-width :func:`text_grid` texts rather
than ``rich.table.Table`` (rich measures every table cell on every frame: the satellites
alone took 12 ms a frame as a Table, 1.3 ms as a text grid), so a frame stays cheap for
the render thread, which shares the GIL with the filter.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from rich.cells import cell_len, set_cell_size
from rich.console import Console, ConsoleOptions, Group, RenderableType, RenderResult
from rich.measure import Measurement
from rich.panel import Panel
from rich.segment import Segment
from rich.text import Text

from coopnav_mav.ui.view import (
    SAT_GATED,
    SAT_USED,
    DashboardView,
    HealthView,
    SatView,
    UgvView,
)

DASH = "—"
UNKNOWN = "unknown"
MAP_COLS, MAP_ROWS = 40, 20  # text cells; a braille cell is 2x4 dots -> 80x80 dots
MAP_MIN_SPAN_M = 10.0  # the map never zooms in further than this across
MAP_MARGIN = 1.08  # room around the outermost feature
MAX_SAT_ROWS = 14  # the highest satellites; a caption counts the rest
SPARK_WIDTH = 40  # newest PDOP samples drawn
PDOP_SCALE = (1.0, 30.0)  # the history's logarithmic scale; above its top: the top bar
LINK_SLOW_S = 2.0  # last-seen age drawn as a warning ...
LINK_LOST_S = 5.0  # ... and as lost
ROOMY_WIDTH, ROOMY_HEIGHT = 100, 37  # from this size on, the map and the satellites' table
WIDE_WIDTH, WIDE_HEIGHT = 160, 46  # from this size on, three columns
BIG = 1e6  # numbers at least this large switch to 3 significant digits

GLYPH_UAV, GLYPH_UGV, GLYPH_TARGET = "A", "G", "X"
GLYPH_MORE_UGVS = "g"  # every UGV after the first
_SPARKS = "▁▂▃▄▅▆▇█"
# braille dot bits by (row 0..3, column 0..1) inside a cell (Unicode 2800 block)
_BRAILLE = np.array([[0x01, 0x08], [0x02, 0x10], [0x04, 0x20], [0x40, 0x80]], dtype=np.uint8)

S_OK, S_WARN, S_BAD, S_DIM = "green", "yellow", "bold red", "dim"
S_PATH, S_KEEPOUT, S_TARGET = "cyan", "red", "bold magenta"
S_UAV, S_UGV = "bold white on blue", "bold black on green"


# ---------------------------------------------------------------- formatting


def fmt(x: float | None, spec: str = ".2f", unit: str = "", big: float = BIG) -> str:
    """``x`` in ``spec`` with its unit; "—" for None/NaN, "∞" for infinities, and 3
    significant digits from ``big`` on (so a wild value cannot widen a column)."""
    if x is None or math.isnan(x):
        return DASH
    if math.isinf(x):
        s = "∞" if x > 0 else "-∞"
    elif abs(x) >= big:
        s = f"{x:.3g}"
    else:
        s = format(x, spec)
    if not unit:
        return s
    return f"{s}{unit}" if unit == "°" else f"{s} {unit}"


def _clean(s: str, limit: int = 120) -> str:
    """Text from the app as one printable line (a stray escape or newline must not break
    the terminal's layout)."""
    return "".join(c if c.isprintable() else "?" for c in s[:limit])


def _ratio_style(r: float) -> str:
    if math.isnan(r):
        return S_DIM
    return S_OK if r <= 0.5 else S_WARN if r <= 1.0 else S_BAD


def _elapsed(s: float) -> str:
    if not math.isfinite(s) or s < 0 or s >= 1e7:
        return fmt(s, ".0f", "s")
    m, sec = divmod(int(s), 60)
    h, m = divmod(m, 60)
    return f"{h}:{m:02d}:{sec:02d}"


# ---------------------------------------------------------------- layout


class _BySize:
    """One of several arrangements, chosen by the console's size when drawn
    (:func:`layout_for`); each is built only when chosen."""

    def __init__(self, view: DashboardView):
        self.view = view

    def __rich_console__(self, console: Console, options: ConsoleOptions) -> RenderResult:
        height = options.height or options.max_height
        yield LAYOUTS[layout_for(options.max_width, height)](self.view, options.max_width, height)

    def __rich_measure__(self, console: Console, options: ConsoleOptions) -> Measurement:
        return Measurement(min(40, options.max_width), options.max_width)


def layout_for(width: int, height: int | None) -> str:
    """``compact``, ``roomy`` or ``wide`` (module docstring) for a console of ``width``
    columns and ``height`` rows (None: unknown, taken as tall)."""
    h = height if height else 10**6
    if width >= WIDE_WIDTH and h >= WIDE_HEIGHT:
        return "wide"
    if width >= ROOMY_WIDTH and h >= ROOMY_HEIGHT:
        return "roomy"
    return "compact"


class _Beside:
    """Two renderables side by side, one of them ``fixed_width`` columns wide (``left``
    when ``fixed_left``, else ``right``) and the other taking the rest, when that leaves
    it at least ``min_flex`` columns; stacked otherwise.

    Each side is rendered once at its exact width and the lines are zipped (a
    ``Table.grid`` would first measure the nested contents: twice the time)."""

    def __init__(
        self,
        left: RenderableType,
        right: RenderableType,
        *,
        fixed_width: int,
        min_flex: int,
        fixed_left: bool = True,
    ):
        self.left, self.right = left, right
        self.fixed_width, self.min_flex, self.fixed_left = fixed_width, min_flex, fixed_left

    def __rich_console__(self, console: Console, options: ConsoleOptions) -> RenderResult:
        flex = options.max_width - self.fixed_width
        if flex < self.min_flex:
            yield self.left
            yield self.right
            return
        widths = (self.fixed_width, flex) if self.fixed_left else (flex, self.fixed_width)
        sides = [
            console.render_lines(r, options.update_width(w).update(height=None), pad=True)
            for r, w in zip((self.left, self.right), widths, strict=True)
        ]
        height = max(len(lines) for lines in sides)
        left, right = (
            Segment.set_shape(lines, w, height) for lines, w in zip(sides, widths, strict=True)
        )
        new_line = Segment.line()
        for a, b in zip(left, right, strict=True):
            yield from a
            yield from b
            yield new_line

    def __rich_measure__(self, console: Console, options: ConsoleOptions) -> Measurement:
        return Measurement(min(self.fixed_width, options.max_width), options.max_width)


Cell = str | tuple[str, str]  # text, or (text, style)


def _fit(s: str, width: int, right: bool) -> str:
    """``s`` in exactly ``width`` terminal cells (cropped with "…", padded)."""
    if cell_len(s) > width:
        s = set_cell_size(s, width - 1) + "…" if width > 1 else set_cell_size(s, width)
    pad = " " * (width - cell_len(s))
    return pad + s if right else s + pad


def text_grid(rows: Sequence[Sequence[Cell]], cols: Sequence[int], header_rows: int = 0) -> Text:
    """Rows of cells in fixed-width columns as one styled ``Text`` (a column width < 0 is
    right-aligned), the first ``header_rows`` in bold; one space between columns.

    What a ``rich.table.Table`` would draw for these small tables, at a sixth of the cost
    (rich measures every cell of a table on every frame)."""
    t = Text(no_wrap=True, overflow="ellipsis")
    for i, row in enumerate(rows):
        if i:
            t.append("\n")
        for j, (cell, w) in enumerate(zip(row, cols, strict=True)):
            text, style = (cell, "") if isinstance(cell, str) else cell
            t.append(_fit(text, abs(w), w < 0) + (" " if j < len(cols) - 1 else ""), style)
        if i < header_rows:
            t.stylize("bold", len(t) - sum(abs(w) + 1 for w in cols) + 1)
    return t


# ---------------------------------------------------------------- sections


Pair = tuple[str, str] | tuple[str, str, str]  # (label, value) or (label, value, style)


def _line(*pairs: Pair) -> Text:
    """``label value  label value ...`` on one line (never wrapped): labels dim, each value
    in its style."""
    t = Text(no_wrap=True, overflow="ellipsis")
    for i, (label, value, *style) in enumerate(pairs):
        t.append(("  " if i else "") + (f"{label} " if label else ""), S_DIM)
        t.append(value, style[0] if style else "")
    return t


def _panel(title: str, *parts: RenderableType) -> Panel:
    return Panel(Group(*parts), title=title, title_align="left")


def utc_text(t_gps_s: float, date: bool = True) -> str:
    """The UTC clock time of a GPS time (``2022-03-10 07:41:10 UTC``), "unknown" before
    there is one."""
    if not math.isfinite(t_gps_s):
        return f"time {UNKNOWN}"
    from coopnav_mav.core.gnss_time import datetime_from_gps_s

    try:
        d = datetime_from_gps_s(t_gps_s, "utc")
    except (OverflowError, ValueError):
        return f"time {UNKNOWN}"
    return f"{d:%Y-%m-%d %H:%M:%S} UTC" if date else f"{d:%H:%M:%S} UTC"


# (text, style) of each health word; the words say what is wrong in plain terms
def health_words(h: HealthView, n_used: int | None = None) -> list[tuple[str, str]]:
    """The filter's health as calm words, each with its style."""
    if h.stale:
        return [("stale: coasting on the last solution", S_BAD)]
    if not h.initialised:
        return [("filter waiting for its first solution", S_WARN)]
    words: list[tuple[str, str]] = [("filter running", S_OK)]
    if h.predict_only:
        words.append(("predicting only (no measurement this epoch)", S_WARN))
    if h.few_sats:
        few = "few satellites" + (f" ({n_used} used)" if n_used is not None else "")
        words.append((few, S_WARN))
    words.append(("UWB in use", S_OK) if h.uwb_active else ("no UWB range", S_DIM))
    if h.consistency:
        style = S_OK if h.consistency == "consistent" else S_WARN
        words.append((f"NEES {fmt(h.nees_mean, '.1f')}, {h.consistency}", style))
    return words


def _words(words: list[tuple[str, str]]) -> Text:
    t = Text(no_wrap=True, overflow="ellipsis")
    for i, (w, style) in enumerate(words):
        if i:
            t.append(" · ", S_DIM)
        t.append(w, style)
    return t


def _overall_style(h: HealthView) -> str:
    if not h.initialised or h.stale:
        return S_BAD if h.stale else S_WARN
    return S_WARN if h.predict_only or h.few_sats else S_OK


def _status_panel(v: DashboardView, date: bool = True) -> Panel:
    n_used = sum(s.state == SAT_USED for s in v.sats) if v.sats else None
    top = _line(
        ("", utc_text(v.t_gps_s, date), "bold"),
        ("flight", _elapsed(v.flight_s) if math.isfinite(v.flight_s) else UNKNOWN),
        ("up", _elapsed(v.elapsed_s)),
        ("strategy", _clean(v.strategy, 24) or UNKNOWN, "bold"),
        *((("", _clean(v.site, 60), S_DIM),) if v.site else ()),
    )
    news = Text(no_wrap=True, overflow="ellipsis")
    news.append(_clean(v.status), _overall_style(v.health))
    news.append("  ")
    news.append_text(_words(health_words(v.health, n_used)))
    return _panel("Status", top, news)


def _vec_cells(vec: Sequence[float] | None, spec: str = "+.2f") -> list[str]:
    return [DASH] * 3 if vec is None else [fmt(x, spec) for x in vec[:3]]


def _norm(vec: Sequence[float] | None) -> float:
    if vec is None:
        return math.nan
    return math.hypot(*(float(x) for x in vec[:3]))


def _uav_panel(v: DashboardView, full: bool = True) -> Panel:
    """The estimate: 3D error and sigma first, then E/N/U (``full``: velocity and the
    geodetic position too)."""
    u = v.uav
    err3, sig3 = _norm(u.err_enu_m), _norm(u.sigma_enu_m)
    if not math.isfinite(sig3):
        head = Text("no solution yet", S_DIM)
    else:
        over = u.err_enu_m is not None and err3 > 3.0 * sig3
        head = _line(
            ("3D error", fmt(err3, ".2f", "m") if u.err_enu_m is not None else "unknown (no truth)",
             S_BAD if over else "bold"),
            ("σ", fmt(sig3, ".2f", "m"), "bold"),
            *((("", "(>3σ)", S_BAD),) if over else ()),
        )  # fmt: skip
    err: list[Cell] = list(_vec_cells(u.err_enu_m, "+.2f"))
    if u.err_enu_m is not None:
        # an error beyond 3 sigma: the filter is over-confident (or the truth is off)
        err = [
            (c, S_BAD) if abs(e) > 3 * sd else c
            for c, e, sd in zip(err, u.err_enu_m, u.sigma_enu_m, strict=False)
        ]
    rows = [
        [("", S_DIM), "E", "N", "U"],
        [("err m", S_DIM), *err],
        [("1σ m", S_DIM), *_vec_cells(u.sigma_enu_m, ".2f")],
        [("pos m", S_DIM), *_vec_cells(u.pos_enu_m, "+.2f")],
    ]
    if full:
        rows.append([("vel m/s", S_DIM), *_vec_cells(u.vel_enu_mps, "+.2f")])
    table = text_grid(rows, (7, -9, -9, -8), header_rows=1)
    where = _line(
        ("", fmt(u.lat_deg, ".6f", "°")),
        ("", fmt(u.lon_deg, ".6f", "°")),
        ("h", fmt(u.h_m, ".1f", "m")),
    )
    return _panel("UAV estimate", head, table, where)


def sparkline(values: Sequence[float], lo: float, hi: float, width: int = SPARK_WIDTH) -> str:
    """The newest ``width`` values as block characters on the logarithmic scale
    ``lo``..``hi`` (clipped: a value above ``hi`` is the top bar, below ``lo`` the lowest);
    an infinite value (no fix) as "×", an unknown one (NaN) as "·"."""
    x = np.asarray(values[-width:] if width > 0 else (), dtype=float)
    if x.size == 0:
        return ""
    ok = np.isfinite(x) & (x > 0)
    top = len(_SPARKS) - 1
    if not (0 < lo < hi and math.isfinite(hi)):
        level = np.full(x.shape, top // 2)
    else:
        with np.errstate(invalid="ignore", divide="ignore"):
            frac = (np.log(np.where(ok, x, lo)) - math.log(lo)) / (math.log(hi) - math.log(lo))
        level = np.rint(np.clip(frac, 0.0, 1.0) * top).astype(int)
    chars = np.array(list(_SPARKS))[level]
    return "".join(np.where(ok, chars, np.where(np.isinf(x), "×", "·")))


def pdop_text(p: float) -> str:
    """A PDOP for reading: "no fix" when infinite (fewer than four satellites)."""
    if math.isinf(p):
        return "no fix"
    return fmt(p, ".2f" if p < 100 else ".0f")


def _pdop_panel(v: DashboardView, width: int = SPARK_WIDTH) -> Panel:
    d = v.dop
    lo, hi = PDOP_SCALE
    spark = (
        sparkline(d.pdop_gnss_history, lo, hi, width),
        sparkline(d.pdop_aug_history, lo, hi, width),
    )
    w = max(1, len(spark[0]), len(spark[1]))
    t = text_grid(
        [
            [("GNSS", S_DIM), (pdop_text(d.pdop_gnss), S_WARN if math.isinf(d.pdop_gnss) else ""),
             (spark[0], S_WARN)],
            [("UWB", S_DIM), pdop_text(d.pdop_aug), (spark[1], S_OK)],
        ],
        (4, -6, w),
    )  # fmt: skip
    hist = np.asarray(d.pdop_gnss_history[-width:], dtype=float)
    note = Text(style=S_DIM, no_wrap=True, overflow="ellipsis")
    note.append(f"log {lo:g}–{hi:g}")
    if hist.size:
        nofix = int(np.isinf(hist).sum())
        note.append(f" · × no fix: {nofix} of {hist.size} epochs" if nofix else
                    f" · last {hist.size} epochs")  # fmt: skip
    return _panel("PDOP", t, note)


def _uwb_panel(v: DashboardView) -> Panel:
    w = v.uwb
    if not math.isfinite(w.range_m) and not (w.used or w.rejected):
        return _panel("UWB", Text("no range yet", S_DIM),
                      _line(("used", "0"), ("rejected", "0")))  # fmt: skip
    line = _line(
        ("range", fmt(w.range_m, ".2f", "m")),
        ("residual", fmt(w.residual_m, "+.3f", "m")),
    )
    counts = _line(
        ("ratio", fmt(w.test_ratio), _ratio_style(w.test_ratio)),
        ("used", str(w.used)),
        ("rejected", str(w.rejected), S_WARN if w.rejected else ""),
    )
    return _panel("UWB", line, counts, _rtk_lines(v.rtk))


RTK_STYLE = {"fixed": S_OK, "float": S_WARN, "single": S_DIM}


def _rtk_lines(r) -> Group:
    """The relative solution to the UGV: its state, the ratio test and the integers fixed;
    the baseline (UAV minus UGV, ENU) below."""
    pairs: list[Pair] = [("RTK", _clean(r.fix_state, 8), RTK_STYLE.get(r.fix_state, ""))]
    lines: list[RenderableType] = []
    if r.fix_state != "single":
        pairs += [("ratio", fmt(r.ratio, ".1f")), ("fixed", str(r.fixed_count))]
        if r.baseline_enu_m is not None:
            e, n, u = _vec_cells(r.baseline_enu_m, "+.2f")
            lines.append(_line(("baseline E", e), ("N", n), ("U", u + " m")))
    return Group(_line(*pairs), *lines)


def _ugv_lines(v: DashboardView, g: UgvView, full: bool) -> list[Text]:
    mode = _clean(g.mode, 20)
    if not mode and g.armed is None:
        state = _line((g.name, "mode and arming unknown", S_DIM))
    else:
        state = _line(
            (g.name, mode or f"mode {UNKNOWN}", "bold" if mode == "GUIDED" else S_WARN),
            *((("", "armed" if g.armed else "disarmed", S_OK if g.armed else S_WARN),)
              if g.armed is not None else ()),
        )  # fmt: skip
    if not np.isfinite(np.asarray(g.pos_enu_m, dtype=float)).all():
        return [state, Text("no position reported yet", S_DIM)]
    e, n, _u = _vec_cells(g.pos_enu_m, "+.1f")
    pos = _line(("at", f"E {e}  N {n} m"))
    if g.target_enu_m is None:
        target = _line(("target", "none (holding)", S_DIM))
    else:
        te, tn, _ = _vec_cells(g.target_enu_m, "+.1f")
        dist = math.hypot(g.target_enu_m[0] - g.pos_enu_m[0], g.target_enu_m[1] - g.pos_enu_m[1])
        target = _line(("target", f"E {te}  N {tn} m"), ("to go", fmt(dist, ".1f", "m")))
    c = g.keepout_clearance_m
    if math.isfinite(c):
        words = (f"clear by {c:.1f} m", S_OK) if c >= 0 else (f"inside by {-c:.1f} m", S_BAD)
        keep = _line(("keep-out", fmt(v.keepout_radius_m, ".0f", "m")), ("", *words))
    else:
        keep = _line(("keep-out", fmt(v.keepout_radius_m, ".0f", "m")))
    lines = [state, pos, target, keep] if full else [state, pos, keep]
    return lines


def _ugv_panel(v: DashboardView, full: bool = True) -> Panel:
    title = "UGV" if not v.more_ugvs else "UGVs"
    return _panel(title, *(ln for g in v.ugvs for ln in _ugv_lines(v, g, full)))


_STATE_MARK = {SAT_USED: ("✓ used", S_OK), SAT_GATED: ("✗ gated", S_BAD)}


def _sat_order(sats: Sequence[SatView]) -> list[SatView]:
    """Highest first; a satellite without an elevation last."""
    return sorted(sats, key=lambda s: -s.el_deg if math.isfinite(s.el_deg) else math.inf)


def _sat_counts(v: DashboardView) -> str:
    n_used = sum(s.state == SAT_USED for s in v.sats)
    n_gated = sum(s.state == SAT_GATED for s in v.sats)
    return f"{n_used} used  {n_gated} gated  {len(v.sats) - n_used - n_gated} not used"


def _sats_line(v: DashboardView) -> Panel:
    """The satellites folded to their counts (compact)."""
    if not v.sats:
        return _panel("Satellites", Text("none tracked yet", S_DIM))
    return _panel("Satellites", Text(_sat_counts(v), no_wrap=True, overflow="ellipsis"))


def _sats_panel(v: DashboardView, max_rows: int = MAX_SAT_ROWS) -> Panel:
    if not v.sats:
        return _panel("Satellites", Text("none tracked yet", S_DIM))
    shown = _sat_order(v.sats)[: max(1, max_rows)]
    rows: list[list[Cell]] = [
        ["sat", "az", "el", "C/N0", "state", "test"],
        ["", "°", "°", "dB-Hz", "", "ratio"],
    ]
    for s in shown:
        r = s.code_test_ratio
        rows.append(
            [
                _clean(s.sat_id, 8),
                fmt(s.az_deg, ".0f"),
                fmt(s.el_deg, ".0f"),
                fmt(s.cn0_dbhz, ".0f"),
                _STATE_MARK.get(s.state, ("· unused", S_DIM)),
                (fmt(r, ".2f" if not abs(r) >= 10 else ".0f", big=1e5), _ratio_style(r)),
            ]
        )
    caption = _sat_counts(v)
    if len(v.sats) > len(shown):
        caption += f"  (+{len(v.sats) - len(shown)} lower not shown)"
    table = text_grid(rows, (4, -4, -3, -5, 8, -5), header_rows=2)
    return _panel("Satellites", table, Text(caption, style=S_DIM))


def _link_words(age: float) -> tuple[str, str]:
    if not math.isfinite(age):
        return "never heard", S_BAD
    if age > LINK_LOST_S:
        return f"lost {age:.0f} s", S_BAD
    return f"{age:.1f} s ago", S_WARN if age > LINK_SLOW_S else ""


def _rate(hz: float) -> str:
    """A link's rate in at most 7 cells (a lockstep run's thousands of frames a second)."""
    if math.isfinite(hz) and hz >= 9999.5:
        return f"{hz / 1e3:.0f}k Hz"
    return fmt(hz, ".0f", "Hz")


def _links_panel(v: DashboardView) -> Panel:
    if not v.links:
        return _panel("Links", Text("no links", S_DIM))
    rows: list[list[Cell]] = []
    for k in v.links:
        rows.append(
            [
                (_clean(k.name, 6), "bold"),
                _rate(k.rate_hz),
                _link_words(k.last_seen_age_s),
                (f"{k.bad} bad", S_WARN if k.bad else S_DIM),
                (f"{k.lost} lost", S_WARN if k.lost else S_DIM),
            ]
        )
    return _panel("Links", text_grid(rows, (3, -7, 11, -5, -6)))


# ---------------------------------------------------------------- map


def _en(p: Sequence[float] | None) -> np.ndarray | None:
    """The (east, north) of an ENU point, or None when it is absent or not finite."""
    if p is None or len(p) < 2:
        return None
    a = np.array(p[:2], dtype=float)
    return a if np.isfinite(a).all() else None


def _resample(poly: np.ndarray, step: float, cap: int = 4000) -> np.ndarray:
    """Points along the polyline ``poly`` (K, 2) every ``step`` (at most ``cap`` points)."""
    if len(poly) < 2:
        return poly
    seg = np.hypot(*np.diff(poly, axis=0).T)
    s = np.concatenate(([0.0], np.cumsum(seg)))
    total = float(s[-1])
    if not (math.isfinite(total) and total > 0):
        return poly
    q = np.linspace(0.0, total, int(min(cap, max(2, total / step + 1))))
    return np.column_stack((np.interp(q, s, poly[:, 0]), np.interp(q, s, poly[:, 1])))


def map_canvas(v: DashboardView, cols: int = MAP_COLS, rows: int = MAP_ROWS) -> tuple[Text, str]:
    """The top-down map (north up, east right, equal scale on both axes: a braille dot is
    about square on a terminal) as one ``Text`` of ``rows`` lines of ``cols`` cells, and
    its scale note.

    It fits the UAV (:data:`GLYPH_UAV`), each UGV (:data:`GLYPH_UGV`, the others
    :data:`GLYPH_MORE_UGVS`) and its path (braille dots), the targets
    (:data:`GLYPH_TARGET`) and the keep-out circle about the UAV."""
    uav = _en(v.uav.pos_enu_m)
    ugvs = [_en(g.pos_enu_m) for g in v.ugvs]
    tgts = [_en(g.target_enu_m) for g in v.ugvs]
    path = np.array([p[:2] for g in v.ugvs for p in g.path_enu_m if len(p) >= 2],
                    dtype=float).reshape(-1, 2)  # fmt: skip
    path = path[np.isfinite(path).all(axis=1)]
    r = v.keepout_radius_m
    circle = uav is not None and math.isfinite(r) and r > 0
    pts = [p for p in (uav, *ugvs, *tgts) if p is not None] + list(path)
    if circle:
        pts += [uav - r, uav + r]
    blank = Text("\n".join([" " * cols] * rows), no_wrap=True)
    if not pts:
        return blank, "no positions yet"
    P = np.array(pts)
    with np.errstate(over="ignore", invalid="ignore"):
        lo, hi = P.min(axis=0), P.max(axis=0)
        span = max(float(np.max(hi - lo)) * MAP_MARGIN, MAP_MIN_SPAN_M)
        centre = (lo + hi) / 2
    W, H = 2 * cols, 4 * rows
    m_per_dot = span / min(W, H)
    if not (math.isfinite(span) and math.isfinite(m_per_dot) and np.isfinite(centre).all()):
        return blank, "positions out of range"
    west, north = centre[0] - W / 2 * m_per_dot, centre[1] + H / 2 * m_per_dot

    def dots(en: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        en = np.atleast_2d(en)
        x = np.clip(np.floor((en[:, 0] - west) / m_per_dot), 0, W - 1).astype(int)
        y = np.clip(np.floor((north - en[:, 1]) / m_per_dot), 0, H - 1).astype(int)
        return y, x

    def layer(en: np.ndarray) -> np.ndarray:
        bits = np.zeros((rows, cols), dtype=np.uint8)
        if len(en):
            y, x = dots(en)
            np.bitwise_or.at(bits, (y // 4, x // 2), _BRAILLE[y % 4, x % 2])
        return bits

    # each UGV's path on its own (a polyline from one UGV's last point to the next's first
    # would draw a line no UGV drove)
    path_bits = np.zeros((rows, cols), dtype=np.uint8)
    for g in v.ugvs:
        pg = np.array([p[:2] for p in g.path_enu_m if len(p) >= 2], dtype=float).reshape(-1, 2)
        path_bits |= layer(_resample(pg[np.isfinite(pg).all(axis=1)], m_per_dot / 2))
    ring_bits = np.zeros_like(path_bits)
    if circle:
        n = int(min(2000, max(64, 4 * math.pi * r / m_per_dot)))
        th = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
        ring_bits = layer(uav + r * np.column_stack((np.cos(th), np.sin(th))))
    # one code point and one style index per cell; glyphs drawn last, the UAV on top
    dotted = path_bits | ring_bits
    code = np.where(dotted > 0, 0x2800 + dotted.astype(np.uint32), 0x20).astype(np.uint32)
    style = np.where(path_bits > 0, 1, np.where(ring_bits > 0, 2, 0))
    styles = ["", S_PATH, S_KEEPOUT]
    marks = [(t, GLYPH_TARGET, S_TARGET) for t in tgts]
    marks += [(g, GLYPH_UGV if i == 0 else GLYPH_MORE_UGVS, S_UGV) for i, g in enumerate(ugvs)]
    for p, glyph, s in (*marks, (uav, GLYPH_UAV, S_UAV)):
        if p is not None:
            y, x = dots(p)
            code[y[0] // 4, x[0] // 2] = ord(glyph)
            style[y[0] // 4, x[0] // 2] = len(styles)
            styles.append(s)
    nl = np.full((rows, 1), ord("\n"), dtype=np.uint32)
    flat_code = np.hstack((code, nl)).ravel()[:-1]
    flat_style = np.hstack((style, np.zeros((rows, 1), dtype=style.dtype))).ravel()[:-1]
    canvas = Text(flat_code.tobytes().decode("utf-32-le"), no_wrap=True, overflow="crop")
    edges = np.flatnonzero(np.diff(flat_style)) + 1
    starts, ends = np.r_[0, edges], np.r_[edges, flat_style.size]
    for a, b in zip(starts.tolist(), ends.tolist(), strict=True):
        if flat_style[a]:
            canvas.stylize(styles[flat_style[a]], a, b)
    note = f"N up, {fmt(span, '.0f', 'm')} across ({fmt(2 * m_per_dot, '.2g', 'm')} per column)"
    return canvas, note


def _map_panel(v: DashboardView, cols: int = MAP_COLS, rows: int = MAP_ROWS) -> Panel:
    canvas, note = map_canvas(v, cols, rows)
    legend = Text.assemble(
        (GLYPH_UAV, S_UAV), " UAV ", (GLYPH_UGV, S_UGV), " UGV ", (GLYPH_TARGET, S_TARGET),
        " target ", ("⠿", S_PATH), " path ", ("○", S_KEEPOUT), " keep-out",
        no_wrap=True, overflow="ellipsis",
    )  # fmt: skip
    body = Group(canvas, Text(note, style=S_DIM, no_wrap=True, overflow="ellipsis"), legend)
    return Panel(body, title="Map", title_align="left", width=cols + 2, padding=0)


# ---------------------------------------------------------------- the view


def _two(left: RenderableType, right: RenderableType, width: int, left_width: int):
    return _Beside(left, right, fixed_width=left_width, min_flex=max(1, width - left_width))


def _compact(v: DashboardView, width: int, height: int) -> RenderableType:
    """80 x 24: the essentials in two columns (about 20 rows), no map."""
    half = width // 2
    left = Group(_uav_panel(v, full=False), _pdop_panel(v, width=max(8, half - 16)))
    right = Group(_uwb_panel(v), _ugv_panel(v, full=False), _sats_line(v), _links_panel(v))
    if width < 2 * 38:  # too narrow for two columns: stacked
        return Group(_status_panel(v, date=False), left, right)
    return Group(_status_panel(v, date=False), _two(left, right, width, half))


def _roomy(v: DashboardView, width: int, height: int) -> RenderableType:
    """120 x 40: the estimate panels on the left; the map, the links and the highest
    satellites on the right (the map takes the rows they leave)."""
    map_cols = min(56, max(MAP_COLS, width - 62))
    map_rows = max(12, min(MAP_ROWS, height - 25))  # status 4, links 4, satellites 12, spare 1
    right = Group(_map_panel(v, map_cols, map_rows), _links_panel(v), _sats_panel(v, max_rows=7))
    left_w = width - (map_cols + 2)
    left = Group(_uav_panel(v), _pdop_panel(v, width=max(8, left_w - 16)), _uwb_panel(v),
                 _ugv_panel(v))  # fmt: skip
    return Group(_status_panel(v), _two(left, right, width, left_w))


def _wide(v: DashboardView, width: int, height: int) -> RenderableType:
    """200 x 50: estimate | map | satellites and links (the map as tall as the rows allow)."""
    side = 48
    map_cols = max(MAP_COLS, min(90, width - 2 * side - 2))
    map_rows = max(MAP_ROWS, min(2 * map_cols // 4, height - 9))  # status, border, notes, spare
    left = Group(_uav_panel(v), _pdop_panel(v, width=side - 16), _uwb_panel(v), _ugv_panel(v))
    right = Group(_sats_panel(v), _links_panel(v))
    middle = _map_panel(v, map_cols, map_rows)
    rest = _Beside(middle, right, fixed_width=map_cols + 2, min_flex=side)
    return Group(_status_panel(v), _two(left, rest, width, side))


LAYOUTS = {"compact": _compact, "roomy": _roomy, "wide": _wide}


def render(view: DashboardView) -> RenderableType:
    """The whole dashboard for ``view`` (pure: nothing is printed or read), arranged for
    the console it is drawn on (module docstring)."""
    return _BySize(view)
