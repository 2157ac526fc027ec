"""The live dashboard as a pure view: ``render(view) -> rich renderable``.

No I/O, no clock, no state: the same :class:`~coopnav_mav.ui.view.DashboardView` always
gives the same renderable, so it is tested on a recording ``Console`` (rich's own style)
and drawn at a bounded rate by :class:`coopnav_mav.ui.live.LiveDashboard`.

Sections (panel titles): "Status" (time, strategy, status line, the filter's health
flags), "Map" (top-down ENU, north up), "UAV estimate", "PDOP", "UWB", "UGV",
"Satellites", "Links".  From :data:`WIDE` columns on the map sits beside the estimate
panels and the satellites beside the links; at 80 the map sits beside the satellites and
the rest is stacked below; narrower, everything is stacked.  Colour marks health, and
every warning also carries a word or mark, so the view reads with ``color_system=None``.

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

from coopnav_mav.ui.view import SAT_GATED, SAT_USED, DashboardView, HealthView, SatView

DASH = "—"
MAP_COLS, MAP_ROWS = 40, 20  # text cells; a braille cell is 2x4 dots -> 80x80 dots
MAP_MIN_SPAN_M = 10.0  # the map never zooms in further than this across
MAP_MARGIN = 1.08  # room around the outermost feature
MAX_SAT_ROWS = 14  # the highest satellites; a caption counts the rest
SPARK_WIDTH = 40  # newest PDOP samples drawn
LINK_SLOW_S = 2.0  # last-seen age drawn as a warning ...
LINK_LOST_S = 5.0  # ... and as lost (with a "!")
WIDE = 96  # from this console width on, the wide arrangement
MAP_WIDTH = MAP_COLS + 2  # the map panel: canvas and border
LINKS_WIDTH = 40
BIG = 1e6  # numbers at least this large switch to 3 significant digits

GLYPH_UAV, GLYPH_UGV, GLYPH_TARGET = "A", "G", "X"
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


class _ByWidth:
    """``wide`` on a console at least ``min_width`` columns wide, ``narrow`` otherwise
    (both are built up front; choosing is all this does)."""

    def __init__(self, wide: RenderableType, narrow: RenderableType, min_width: int):
        self.wide, self.narrow, self.min_width = wide, narrow, min_width

    def __rich_console__(self, console: Console, options: ConsoleOptions) -> RenderResult:
        yield self.wide if options.max_width >= self.min_width else self.narrow

    def __rich_measure__(self, console: Console, options: ConsoleOptions) -> Measurement:
        return Measurement(min(self.min_width, options.max_width), options.max_width)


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


def _health_text(h: HealthView) -> Text:
    # (label, value, is the value the good one)
    flags = (
        ("initialised", h.initialised, h.initialised),
        ("predict-only", h.predict_only, not h.predict_only),
        ("few sats", h.few_sats, not h.few_sats),
        ("uwb active", h.uwb_active, h.uwb_active),
        ("stale", h.stale, not h.stale),
    )
    t = Text()
    for i, (label, value, good) in enumerate(flags):
        if i:
            t.append("  ")
        word = "yes" if value else "no"
        # a bad value is also written in capitals with a "!", for a colourless terminal
        t.append(f"{label} ")
        t.append(word if good else f"{word.upper()}!", style=S_OK if good else S_BAD)
    if h.consistency:
        t.append("  NEES ")
        t.append(fmt(h.nees_mean, ".1f"))
        t.append(" (ratio " + fmt(h.nees_ratio, ".2f") + ") ")
        t.append(h.consistency, style=S_OK if h.consistency == "consistent" else S_WARN)
    return t


def _overall_style(h: HealthView) -> str:
    if not h.initialised or h.stale:
        return S_BAD
    return S_WARN if h.predict_only or h.few_sats else S_OK


def _status_panel(v: DashboardView) -> Panel:
    top = _line(
        ("t_gps", fmt(v.t_gps_s, ".1f", "s", big=1e12)),
        ("elapsed", _elapsed(v.elapsed_s)),
        ("strategy", _clean(v.strategy, 24) or DASH, "bold"),
        ("", _clean(v.status), _overall_style(v.health)),
    )
    return _panel("Status", top, _health_text(v.health))


def _vec_cells(vec: Sequence[float] | None, spec: str = "+.2f") -> list[str]:
    return [DASH] * 3 if vec is None else [fmt(x, spec) for x in vec[:3]]


def _uav_panel(v: DashboardView) -> Panel:
    u = v.uav
    err: list[Cell] = list(_vec_cells(u.err_enu_m, "+.2f"))
    if u.err_enu_m is not None:
        # an error beyond 3 sigma: the filter is over-confident (or the truth is off)
        err = [
            (c, S_BAD) if abs(e) > 3 * sd else c
            for c, e, sd in zip(err, u.err_enu_m, u.sigma_enu_m, strict=False)
        ]
    label = [("", S_DIM), ("pos m", S_DIM), ("vel m/s", S_DIM), ("err m", S_DIM), ("1σ m", S_DIM)]
    table = text_grid(
        [
            [label[0], "E", "N", "U"],
            [label[1], *_vec_cells(u.pos_enu_m, "+.2f")],
            [label[2], *_vec_cells(u.vel_enu_mps, "+.2f")],
            [label[3], *err],
            [label[4], *_vec_cells(u.sigma_enu_m, ".2f")],
        ],
        (8, -10, -10, -10),
        header_rows=1,
    )
    where = _line(
        ("lat", fmt(u.lat_deg, ".6f", "°")),
        ("lon", fmt(u.lon_deg, ".6f", "°")),
        ("h", fmt(u.h_m, ".2f", "m")),
    )
    return _panel("UAV estimate", where, table)


def sparkline(values: Sequence[float], lo: float, hi: float, width: int = SPARK_WIDTH) -> str:
    """The newest ``width`` values as block characters on the scale ``lo``..``hi``
    (non-finite values as "·")."""
    x = np.asarray(values[-width:] if width > 0 else (), dtype=float)
    if x.size == 0:
        return ""
    ok = np.isfinite(x)
    span = hi - lo
    if not (math.isfinite(span) and span > 0):
        level = np.full(x.shape, len(_SPARKS) // 2)
    else:
        with np.errstate(invalid="ignore", over="ignore"):
            level = np.clip((x - lo) / span * (len(_SPARKS) - 1), 0, len(_SPARKS) - 1)
        level = np.where(ok, np.rint(np.nan_to_num(level)), 0).astype(int)
    chars = np.array(list(_SPARKS))[level]
    return "".join(np.where(ok, chars, "·"))


def _pdop_panel(v: DashboardView) -> Panel:
    d = v.dop
    both = np.asarray(d.pdop_gnss_history[-SPARK_WIDTH:] + d.pdop_aug_history[-SPARK_WIDTH:])
    fin = both[np.isfinite(both)] if both.size else both
    lo, hi = (float(fin.min()), float(fin.max())) if fin.size else (math.nan, math.nan)
    spark = (
        sparkline(d.pdop_gnss_history, lo, hi),
        sparkline(d.pdop_aug_history, lo, hi),
    )
    width = max(1, len(spark[0]), len(spark[1]))
    t = text_grid(
        [
            [("GNSS", S_DIM), fmt(d.pdop_gnss), (spark[0], S_WARN)],
            [("aug", S_DIM), fmt(d.pdop_aug), (spark[1], S_OK)],
        ],
        (4, -6, width),
    )
    note = Text(style=S_DIM, no_wrap=True, overflow="ellipsis")
    g, a = d.pdop_gnss, d.pdop_aug
    if math.isfinite(g) and math.isfinite(a) and g > 0:
        note.append(f"UWB changes PDOP by {fmt(100.0 * (a - g) / g, '+.0f', '%')}", style="")
    if fin.size:
        note.append(f"   scale {fmt(lo)}..{fmt(hi)}")
    return _panel("PDOP", t, note)


def _uwb_panel(v: DashboardView) -> Panel:
    w = v.uwb
    line = _line(
        ("range", fmt(w.range_m, ".2f", "m")),
        ("residual", fmt(w.residual_m, "+.3f", "m")),
        ("test ratio", fmt(w.test_ratio), _ratio_style(w.test_ratio)),
    )
    counts = _line(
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


def _ugv_panel(v: DashboardView) -> Panel:
    g = v.ugv
    e, n, u = _vec_cells(g.pos_enu_m, "+.1f")
    pos = _line(("pos", f"E {e}  N {n}  U {u} m"))
    if g.target_enu_m is None:
        target = _line(("target", f"{DASH} (holding)", S_DIM))
    else:
        te, tn, _ = _vec_cells(g.target_enu_m, "+.1f")
        dist = math.hypot(g.target_enu_m[0] - g.pos_enu_m[0], g.target_enu_m[1] - g.pos_enu_m[1])
        target = _line(("target", f"E {te}  N {tn} m"), ("to go", fmt(dist, ".1f", "m")))
    mode = _clean(g.mode, 20) or DASH
    state = _line(
        ("mode", mode, "bold" if mode == "GUIDED" else S_WARN),
        ("", "armed", S_OK) if g.armed else ("", "DISARMED", S_WARN),
    )
    c = g.keepout_clearance_m
    clearance = fmt(c, "+.1f", "m") + (" INSIDE!" if c < 0 else "")
    keep = _line(
        ("keep-out", fmt(v.keepout_radius_m, ".0f", "m")),
        ("clearance", clearance, S_BAD if c < 0 else S_OK),
    )
    return _panel("UGV", pos, target, state, keep)


_STATE_MARK = {SAT_USED: ("✓ used", S_OK), SAT_GATED: ("✗ gated", S_BAD)}


def _sat_order(sats: Sequence[SatView]) -> list[SatView]:
    """Highest first; a satellite without an elevation last."""
    return sorted(sats, key=lambda s: -s.el_deg if math.isfinite(s.el_deg) else math.inf)


def _sats_panel(v: DashboardView) -> Panel:
    shown = _sat_order(v.sats)[:MAX_SAT_ROWS]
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
    n_used = sum(s.state == SAT_USED for s in v.sats)
    n_gated = sum(s.state == SAT_GATED for s in v.sats)
    caption = f"{n_used} used  {n_gated} gated  {len(v.sats) - n_used - n_gated} not used"
    if len(v.sats) > len(shown):
        caption += f"  (+{len(v.sats) - len(shown)} lower not shown)"
    table = text_grid(rows, (4, -4, -3, -5, 8, -5), header_rows=2)
    if not v.sats:
        return _panel("Satellites", Text("no satellites", S_DIM))
    return _panel("Satellites", table, Text(caption, style=S_DIM))


def _links_panel(v: DashboardView) -> Panel:
    rows: list[list[Cell]] = [["link", "rate", "age", "bad", "lost"], ["", "Hz", "s", "", ""]]
    for k in v.links:
        age = k.last_seen_age_s
        lost = not age <= LINK_LOST_S  # NaN (never seen) counts as lost
        style = S_BAD if lost else S_WARN if age > LINK_SLOW_S else ""
        rows.append(
            [
                _clean(k.name, 12),
                fmt(k.rate_hz, ".1f"),
                (fmt(age, ".1f") + (" !" if lost else ""), style),
                (str(k.bad), S_WARN if k.bad else ""),
                (str(k.lost), S_WARN if k.lost else ""),
            ]
        )
    if not v.links:
        return _panel("Links", Text("no links", S_DIM))
    return _panel("Links", text_grid(rows, (6, -7, -7, -5, -5), header_rows=2))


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

    It fits the UAV (:data:`GLYPH_UAV`), the UGV (:data:`GLYPH_UGV`) and its path (braille
    dots), the target (:data:`GLYPH_TARGET`) and the keep-out circle about the UAV."""
    uav, ugv, tgt = _en(v.uav.pos_enu_m), _en(v.ugv.pos_enu_m), _en(v.ugv.target_enu_m)
    path = np.array([p[:2] for p in v.ugv.path_enu_m if len(p) >= 2], dtype=float).reshape(-1, 2)
    path = path[np.isfinite(path).all(axis=1)]
    r = v.keepout_radius_m
    circle = uav is not None and math.isfinite(r) and r > 0
    pts = [p for p in (uav, ugv, tgt) if p is not None] + list(path)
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

    path_bits = layer(_resample(path, m_per_dot / 2))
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
    for p, glyph, s in (
        (tgt, GLYPH_TARGET, S_TARGET),
        (ugv, GLYPH_UGV, S_UGV),
        (uav, GLYPH_UAV, S_UAV),
    ):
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


def _map_panel(v: DashboardView) -> Panel:
    canvas, note = map_canvas(v)
    legend = Text.assemble(
        (GLYPH_UAV, S_UAV),
        " UAV ",
        (GLYPH_UGV, S_UGV),
        " UGV ",
        (GLYPH_TARGET, S_TARGET),
        " target ",
        ("⠿", S_PATH),
        " path ",
        ("○", S_KEEPOUT),
        " keep-out",
        no_wrap=True,
        overflow="ellipsis",
    )
    body = Group(canvas, Text(note, style=S_DIM, no_wrap=True, overflow="ellipsis"), legend)
    return Panel(body, title="Map", title_align="left", width=MAP_WIDTH, padding=0)


# ---------------------------------------------------------------- the view


def render(view: DashboardView) -> RenderableType:
    """The whole dashboard for ``view`` (pure: nothing is printed or read).

    At least :data:`WIDE` columns: the map beside the estimate panels, the satellites
    beside the links; narrower: the map beside the satellites, the rest below; narrower
    than the map and the satellites side by side, everything stacked."""
    status, map_ = _status_panel(view), _map_panel(view)
    uav, pdop, uwb, ugv = _uav_panel(view), _pdop_panel(view), _uwb_panel(view), _ugv_panel(view)
    sats, links = _sats_panel(view), _links_panel(view)
    wide = Group(
        status,
        _Beside(map_, Group(uav, pdop, uwb, ugv), fixed_width=MAP_WIDTH, min_flex=WIDE - MAP_WIDTH),
        _Beside(
            sats, links, fixed_width=LINKS_WIDTH, min_flex=WIDE - LINKS_WIDTH, fixed_left=False
        ),
    )
    narrow = Group(
        status, _Beside(map_, sats, fixed_width=MAP_WIDTH, min_flex=36), uav, pdop, uwb, ugv, links
    )
    return _ByWidth(wide, narrow, WIDE)
