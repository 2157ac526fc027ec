"""The dashboard: a pure render on a recording Console (rich's own style), and the live runner."""

from __future__ import annotations

import dataclasses
import io
import math
import threading
import time
from datetime import timedelta

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from rich.cells import cell_len
from rich.console import Console

from coopnav_mav.core.gnss_time import GPS_EPOCH
from coopnav_mav.ui.dashboard import (
    DASH,
    GLYPH_TARGET,
    GLYPH_UAV,
    GLYPH_UGV,
    MAP_COLS,
    MAP_ROWS,
    MAX_SAT_ROWS,
    fmt,
    layout_for,
    map_canvas,
    render,
    sparkline,
)
from coopnav_mav.ui.live import LiveDashboard
from coopnav_mav.ui.view import (
    SAT_GATED,
    SAT_UNUSED,
    SAT_USED,
    DashboardView,
    DopView,
    HealthView,
    LinkView,
    RtkView,
    SatView,
    UavView,
    UgvView,
    UwbView,
    decimate_path,
)
from coopnav_tools.sample_view import example_view

TITLES = ("Status", "Map", "UAV estimate", "PDOP", "UWB", "UGV", "Satellites", "Links")


SIZES = ((80, 24), (120, 40), (200, 50))  # what a terminal gives: compact, roomy, wide


def text_of(view: DashboardView, width: int = 120, height: int = 40) -> str:
    """The view drawn on rich's recording console of ``width`` x ``height``."""
    console = Console(width=width, height=height, color_system=None, record=True,
                      file=io.StringIO())  # fmt: skip
    console.print(render(view))
    return console.export_text()


def line_with(text: str, needle: str) -> str:
    hits = [ln for ln in text.splitlines() if needle in ln]
    assert hits, f"no line with {needle!r} in\n{text}"
    return hits[0]


def glyph_at(lines: list[str], glyph: str) -> tuple[int, int]:
    hits = [(i, ln.index(glyph)) for i, ln in enumerate(lines) if glyph in ln]
    assert len(hits) == 1, f"{glyph!r} found {len(hits)} times in\n" + "\n".join(lines)
    return hits[0]


def is_braille(c: str) -> bool:
    return 0x2801 <= ord(c) <= 0x28FF


def canvas(view: DashboardView) -> tuple[list[str], str]:
    text, note = map_canvas(view)
    return text.plain.split("\n"), note


def geometry(uav=(0.0, 0.0, 0.0), ugv=None, target=None, radius=math.nan, path=()):
    return DashboardView(
        keepout_radius_m=radius,
        uav=UavView(pos_enu_m=uav),
        ugv=UgvView(
            pos_enu_m=ugv if ugv is not None else (math.nan,) * 3,
            target_enu_m=target,
            path_enu_m=path,
        ),
    )


# ------------------------------------------------------------------ the sections


def test_every_section_title_is_present_when_there_is_room():
    out = text_of(example_view(), 200, 50)
    for title in TITLES:
        assert f" {title} " in out, title


def test_the_uwb_panel_has_the_relative_solution_line():
    fixed = RtkView("fixed", 12.345, 7, (-81.234, 40.5, 29.75))
    out = text_of(dataclasses.replace(example_view(), rtk=fixed))
    for s in ("RTK fixed", "ratio 12.3", "fixed 7", "baseline E -81.23  N +40.50  U +29.75 m"):
        assert s in out, s
    single = text_of(dataclasses.replace(example_view(), rtk=RtkView()))
    assert "RTK single" in single and "baseline" not in single and "ratio 12" not in single


def test_numbers_carry_their_units_and_the_time_is_utc():
    v = dataclasses.replace(
        example_view(),
        t_gps_s=1_400_000_123.0,
        keepout_radius_m=70.0,
        uav=UavView(lat_deg=39.6301234, lon_deg=-79.9554321, h_m=312.45),
        uwb=UwbView(range_m=78.31, residual_m=0.034, test_ratio=0.42, used=120, rejected=3),
        ugv=UgvView(
            pos_enu_m=(70.6, 18.8, -30.0),
            target_enu_m=(70.6, 48.8, -30.0),
            mode="GUIDED",
            armed=True,
            keepout_clearance_m=2.5,
        ),
    )
    out = text_of(v)
    # 1980-01-06 + 1400000123 s of GPS time, less the 18 leap seconds of 2024
    utc = GPS_EPOCH + timedelta(seconds=1_400_000_123 - 18)
    for s in (
        f"{utc:%Y-%m-%d %H:%M:%S} UTC",
        "flight 0:02:03",
        "39.630123°",
        "-79.955432°",
        "h 312.4 m",
        "range 78.31 m",
        "residual +0.034 m",
        "ratio 0.42",
        "rejected 3",
        "at E +70.6  N +18.8 m",
        "to go 30.0 m",
        "keep-out 70 m",
        "clear by 2.5 m",
        "GUIDED",
        "armed",
    ):
        assert s in out, s
    assert "1400000123" not in out  # never raw GPS seconds
    inside = dataclasses.replace(v, ugv=dataclasses.replace(v.ugv, keepout_clearance_m=-4.0))
    assert "inside by 4.0 m" in text_of(inside)


def test_the_3d_error_and_sigma_lead_the_estimate():
    uav = UavView(pos_enu_m=(1.0, 2.0, 3.0), sigma_enu_m=(3.0, 4.0, 12.0),
                  err_enu_m=(0.0, 3.0, -4.0))  # fmt: skip
    out = text_of(DashboardView(uav=uav), 80, 24)
    assert "3D error 5.00 m  σ 13.00 m" in out
    far = dataclasses.replace(uav, err_enu_m=(0.0, 30.0, -40.0))
    assert "σ 13.00 m  (>3σ)" in text_of(DashboardView(uav=far), 80, 24)


def test_missing_truth_is_said_beside_the_sigma():
    uav = UavView(pos_enu_m=(1.0, 2.0, 3.0), sigma_enu_m=(0.42, 0.37, 1.12), err_enu_m=None)
    out = text_of(DashboardView(uav=uav))
    assert "3D error unknown (no truth)" in out
    err = line_with(out, "err m")
    assert err.count(DASH) == 3 and not any(c.isdigit() for c in err.split("│")[1])
    assert all(s in line_with(out, "1σ m") for s in ("0.42", "0.37", "1.12"))
    with_truth = dataclasses.replace(uav, err_enu_m=(0.31, -0.22, 0.95))
    err = line_with(text_of(DashboardView(uav=with_truth)), "err m")
    assert all(s in err for s in ("+0.31", "-0.22", "+0.95"))


def test_satellite_rows_with_used_and_gated_marks_highest_first():
    sats = (
        SatView(
            "G05", az_deg=37.0, el_deg=63.0, cn0_dbhz=44.0, state=SAT_USED, code_test_ratio=0.3
        ),
        SatView(
            "E11", az_deg=222.0, el_deg=71.0, cn0_dbhz=39.0, state=SAT_GATED, code_test_ratio=2.7
        ),
        SatView("R03", az_deg=10.0, el_deg=12.0, cn0_dbhz=31.0, state=SAT_UNUSED),
    )
    out = text_of(DashboardView(sats=sats))
    g05, e11, r03 = (line_with(out, s) for s in ("G05", "E11", "R03"))
    assert "✓ used" in g05 and all(s in g05 for s in ("37", "63", "44", "0.30"))
    assert "✗ gated" in e11 and "2.70" in e11
    assert "unused" in r03 and DASH in r03
    rows = out.splitlines()
    assert rows.index(e11) < rows.index(g05) < rows.index(r03)  # by elevation
    assert "1 used  1 gated  1 not used" in out
    assert "C/N0" in out and "dB-Hz" in out


def test_satellites_beyond_the_table_are_counted():
    sats = tuple(SatView(f"G{i:02d}", el_deg=float(80 - i)) for i in range(MAX_SAT_ROWS + 3))
    out = text_of(DashboardView(sats=sats), 200, 50)
    assert f"G{MAX_SAT_ROWS - 1:02d}" in out and f"G{MAX_SAT_ROWS:02d}" not in out
    assert "(+3 lower not shown)" in out


def test_links_in_words():
    links = (
        LinkView("UAV", rate_hz=131.0, last_seen_age_s=0.01, bad=2, lost=0),
        LinkView("UGV", rate_hz=0.0, last_seen_age_s=12.0, bad=0, lost=7),
        LinkView("GCS"),
        LinkView("SIM", rate_hz=23456.0, last_seen_age_s=0.0),  # a lockstep run's pace
    )
    out = text_of(DashboardView(links=links), 80, 24)
    uav, ugv, gcs, sim = (
        line_with(out, "UAV  131 Hz"),
        line_with(out, "UGV    0 Hz"),
        line_with(out, "GCS"),
        line_with(out, "SIM  23k Hz"),
    )
    assert "0.0 s ago" in uav and "2 bad" in uav and "0 lost" in uav
    assert "lost 12 s" in ugv and "7 lost" in ugv
    assert "never heard" in gcs
    assert "0.0 s ago" in sim and "0 bad" in sim


@pytest.mark.parametrize(
    "health, words",
    [
        (HealthView(), ["filter waiting for its first solution"]),
        (HealthView(initialised=True, uwb_active=True), ["filter running", "UWB in use"]),
        (HealthView(initialised=True, few_sats=True), ["few satellites (0 used)", "no UWB range"]),
        (HealthView(initialised=True, predict_only=True), ["predicting only"]),
        (HealthView(initialised=True, stale=True), ["stale: coasting on the last solution"]),
        (HealthView(initialised=True, nees_mean=3.1, nees_ratio=1.0, consistency="consistent"),
         ["NEES 3.1, consistent"]),
    ],
)  # fmt: skip
def test_health_in_calm_words(health, words):
    sats = (SatView("G01", el_deg=40.0),)
    out = text_of(DashboardView(health=health, sats=sats, status="UGV link lost"), 80, 24)
    for w in words:
        assert w in out, (w, out)
    assert "UGV link lost" in out
    assert "!" not in out and "YES" not in out and "INSIDE" not in out


def test_pdop_history_is_logarithmic_clipped_and_shows_no_fix():
    # a start near 2990 and a no-fix stretch: the rest keeps its own bars
    gnss = (2990.0,) + (math.inf,) * 10 + (3.5,) * 9
    aug = (2990.0,) + (3.5,) * 19
    out = text_of(DashboardView(dop=DopView(math.inf, 3.5, gnss, aug)), 80, 24)
    g, a = line_with(out, "GNSS "), line_with(out, "UWB  ")
    assert "no fix" in g and "█" + "×" * 10 + "▄" * 9 in g
    assert "3.50" in a and "█" + "▄" * 19 in a
    assert "log 1–30 · × no fix: 10 of 20 epochs" in out
    assert sparkline((1.0, math.nan, math.inf, 30.0, 900.0), 1.0, 30.0) == "▁·×██"
    assert sparkline((), 1, 30) == "" and sparkline((5.0, 5.0), 5.0, 5.0) == "▄▄"


def test_fmt_degrades_without_raising():
    assert fmt(None) == fmt(math.nan) == DASH
    assert fmt(math.inf, unit="m") == "∞ m" and fmt(-math.inf) == "-∞"
    assert fmt(1e300, "+.2f", "m") == "1e+300 m"
    assert fmt(12.0, ".1f", "°") == "12.0°"


# ------------------------------------------------------------------ the map


def test_map_places_ugv_east_and_target_north_of_the_uav():
    lines, _ = canvas(geometry(ugv=(60.0, 0.0, -30.0), target=(0.0, 40.0, -30.0)))
    (ra, ca), (rg, cg), (rt, ct) = (
        glyph_at(lines, g) for g in (GLYPH_UAV, GLYPH_UGV, GLYPH_TARGET)
    )
    assert rg == ra and cg > ca  # due east: same row, to the right
    assert rt < ra and abs(ct - ca) <= 1  # due north: above, same column
    # one scale for both axes: a cell is 2 x 4 braille dots, so columns / rows = (60/2) / (40/4)
    assert (cg - ca) / (ra - rt) == pytest.approx(3.0, abs=0.3)


def test_map_south_west_and_scale_note():
    lines, note = canvas(geometry(uav=(10.0, 10.0, 30.0), ugv=(-90.0, -90.0, 0.0)))
    (ra, ca), (rg, cg) = glyph_at(lines, GLYPH_UAV), glyph_at(lines, GLYPH_UGV)
    assert rg > ra and cg < ca
    assert len(lines) == MAP_ROWS and all(cell_len(ln) == MAP_COLS for ln in lines)
    assert note.startswith("N up, 108 m across")  # 100 m extent with the 8 % margin


def test_keepout_circle_is_drawn_about_the_uav():
    lines, _ = canvas(geometry(radius=70.0))
    ra, ca = glyph_at(lines, GLYPH_UAV)
    row, col = lines[ra], "".join(ln[ca] for ln in lines)
    assert any(is_braille(c) for c in row[: ca - 10]) and any(is_braille(c) for c in row[ca + 10 :])
    assert any(is_braille(c) for c in col[: ra - 5]) and any(is_braille(c) for c in col[ra + 5 :])
    assert not any(is_braille(c) for ln in lines[ra - 4 : ra + 5] for c in ln[ca - 8 : ca + 9])
    without, _ = canvas(geometry(radius=math.nan))
    assert not any(is_braille(c) for ln in without for c in ln)


def test_ugv_path_is_drawn_where_it_went():
    path = tuple((float(e), 50.0, 0.0) for e in range(-50, 51, 5))  # west to east, north
    lines, _ = canvas(geometry(ugv=path[-1], path=path))
    ra, _ = glyph_at(lines, GLYPH_UAV)
    rg, cg = glyph_at(lines, GLYPH_UGV)
    assert rg < ra
    dotted = [j for j, c in enumerate(lines[rg]) if is_braille(c)]
    assert len(dotted) > MAP_COLS // 2 and max(dotted) < cg  # the trail leads to the UGV
    assert not any(is_braille(c) for ln in lines[rg + 2 :] for c in ln)


def test_map_without_positions_and_with_absurd_ones():
    lines, note = canvas(DashboardView())
    assert note == "no positions yet" and not "".join(lines).strip()
    lines, note = canvas(geometry(uav=(-1e308, 0.0, 0.0), ugv=(1e308, 0.0, 0.0)))
    assert note == "positions out of range"


def test_full_render_holds_the_map():
    out = text_of(example_view(), 200, 50)
    assert " Map " in out and "N up, " in out
    lines, _ = canvas(example_view())
    assert "".join(lines).strip()


# ------------------------------------------------------------------ sizes

ESSENTIALS = ("Status", "UTC", "flight", "3D error", "σ", "err m", "1σ m", "GNSS", "UWB",
              "range 78.31 m", "GUIDED", "UAV  131 Hz", "UGV    5 Hz", "6 used  3 gated")  # fmt: skip


@pytest.mark.parametrize("width, height", SIZES)
def test_fits_the_terminal_and_keeps_the_essentials(width, height):
    out = text_of(example_view(), width, height)
    lines = out.rstrip("\n").splitlines()
    assert len(lines) <= height and max(cell_len(ln) for ln in lines) <= width, len(lines)
    for s in ESSENTIALS:
        assert s in out, (width, height, s)


def test_each_size_uses_its_room():
    small, medium, large = (text_of(example_view(), w, h) for w, h in SIZES)
    assert " Map " not in small and "G05" not in small  # folded away at 80 x 24
    assert " Map " in medium and "G05" in medium and "lower not shown" in medium
    assert "vel m/s" in medium and "vel m/s" not in small
    assert " Map " in large and "lower not shown" not in large  # every satellite
    assert all(f"G{p:02d}" in large for p in (2, 5, 6, 9, 12, 13, 17, 19, 20, 25, 28, 29))
    assert "2024-05-17" in medium and "2024-05-17" not in small  # the date where it fits
    assert layout_for(80, 24) == "compact" and layout_for(120, 40) == "roomy"
    assert layout_for(200, 50) == "wide" and layout_for(200, 30) == "compact"


@pytest.mark.parametrize("width", [100, 80, 60])
def test_never_wider_than_the_console(width):
    out = text_of(example_view(), width, 40)
    assert max(cell_len(ln) for ln in out.splitlines()) <= width
    assert "range 78.31 m" in out


def test_default_view_says_unknown():
    for w, h in SIZES:
        out = text_of(DashboardView(), w, h)
        assert "starting" in out and "time unknown" in out and "flight unknown" in out
        assert "mode and arming unknown" in out and "disarmed" not in out.lower()
        assert "no solution yet" in out and "no range yet" in out and "no links" in out
        assert "none tracked yet" in out
    assert "no positions yet" in text_of(DashboardView(), 120, 40)


def test_a_second_ugv_is_drawn_too():
    v = example_view()
    two = dataclasses.replace(v, more_ugvs=(UgvView(name="UGV 2", pos_enu_m=(-40.0, 10.0, 0.0),
                                                    mode="HOLD", armed=False),))  # fmt: skip
    out = text_of(two, 120, 40)
    assert " UGVs " in out and "UGV 2 HOLD  disarmed" in out
    lines, _ = canvas(two)
    assert sum(ln.count(GLYPH_UGV) for ln in lines) == 1 and "g" in "".join(lines)


def test_view_holds_only_plain_values():
    def walk(x):
        if dataclasses.is_dataclass(x):
            for f in dataclasses.fields(x):
                walk(getattr(x, f.name))
        elif isinstance(x, tuple):
            for y in x:
                walk(y)
        else:
            assert x is None or type(x) in (float, int, str, bool), (type(x), x)

    walk(example_view())
    walk(DashboardView())
    with pytest.raises(dataclasses.FrozenInstanceError):
        example_view().uav.h_m = 1.0  # type: ignore[misc]


def test_decimate_path_keeps_the_ends():
    pts = [(float(i), 0.0, 0.0) for i in range(1001)]
    d = decimate_path(pts, 50)
    assert len(d) == 50 and d[0] == pts[0] and d[-1] == pts[-1]
    assert decimate_path(pts[:10], 50) == tuple(pts[:10]) and decimate_path(pts, 0) == ()


# ------------------------------------------------------------------ random views

num = st.floats(allow_nan=True, allow_infinity=True)
vec = st.tuples(num, num, num)
name = st.text(max_size=60)
count = st.integers(min_value=0, max_value=10**12)
sat = st.builds(
    SatView,
    sat_id=name,
    az_deg=num,
    el_deg=num,
    cn0_dbhz=num,
    state=st.sampled_from((SAT_USED, SAT_GATED, SAT_UNUSED)),
    code_test_ratio=num,
)
views = st.builds(
    DashboardView,
    t_gps_s=num,
    elapsed_s=num,
    flight_s=num,
    site=name,
    status=name,
    strategy=name,
    keepout_radius_m=num,
    uav=st.builds(
        UavView,
        lat_deg=num,
        lon_deg=num,
        h_m=num,
        pos_enu_m=vec,
        vel_enu_mps=vec,
        sigma_enu_m=vec,
        err_enu_m=st.none() | vec,
    ),
    dop=st.builds(
        DopView,
        pdop_gnss=num,
        pdop_aug=num,
        pdop_gnss_history=st.lists(num, max_size=80).map(tuple),
        pdop_aug_history=st.lists(num, max_size=80).map(tuple),
    ),
    sats=st.lists(sat, max_size=20).map(tuple),
    rtk=st.builds(
        RtkView,
        fix_state=st.sampled_from(("single", "float", "fixed")) | name,
        ratio=num,
        fixed_count=count,
        baseline_enu_m=st.none() | vec,
    ),
    uwb=st.builds(
        UwbView,
        range_m=num,
        residual_m=num,
        test_ratio=num,
        used=count,
        rejected=count,
    ),
    ugv=st.builds(
        UgvView,
        pos_enu_m=vec,
        target_enu_m=st.none() | vec,
        mode=name,
        armed=st.none() | st.booleans(),
        keepout_clearance_m=num,
        path_enu_m=st.lists(vec, max_size=30).map(tuple),
    ),
    links=st.lists(
        st.builds(LinkView, name=name, rate_hz=num, last_seen_age_s=num, bad=count, lost=count),
        max_size=4,
    ).map(tuple),
    health=st.builds(HealthView),
)


@settings(max_examples=60, deadline=None)
@given(view=views, size=st.sampled_from(SIZES + ((100, 40), (140, 30))))
def test_random_views_render(view, size):
    out = text_of(view, *size)
    assert " Satellites " in out
    assert max(cell_len(ln) for ln in out.splitlines()) <= size[0]


# ------------------------------------------------------------------ the live runner


class CountingRender:
    """``render`` that counts its calls and remembers the last view (the hook the test
    reads instead of the clock)."""

    def __init__(self):
        self.calls = 0
        self.last: DashboardView | None = None
        self.first = threading.Event()

    def __call__(self, view: DashboardView):
        self.calls += 1
        self.last = view
        self.first.set()
        return render(view)


def terminal() -> Console:
    return Console(file=io.StringIO(), width=100, color_system=None, force_terminal=True)


def test_live_renders_the_last_of_many_updates_a_bounded_number_of_times():
    console, hook = terminal(), CountingRender()
    base = example_view()
    views = [dataclasses.replace(base, status=f"update number {i:04d}") for i in range(1000)]
    dash = LiveDashboard(console, max_hz=10.0, render_fn=hook)
    t0 = time.monotonic()
    dash.start()
    for v in views:
        dash.update(v)
    dash.stop()
    ticks = (time.monotonic() - t0) * 10.0  # render-thread wake-ups the run allowed
    assert hook.last is views[-1] and dash.view is views[-1]
    assert "update number 0999" in console.file.getvalue()
    assert 1 <= hook.calls == dash.frames <= ticks + 1  # + 1: the final frame in stop()
    assert hook.calls < 100
    assert dash.last_error is None


def test_live_draws_from_its_own_thread_and_not_twice_for_one_view():
    console, hook = terminal(), CountingRender()
    with LiveDashboard(console, max_hz=50.0, render_fn=hook) as dash:
        dash.update(example_view())
        assert hook.first.wait(10.0), "the render thread never drew"
        assert hook.calls == 1
    assert hook.calls == 1  # stop() found nothing new to draw
    assert "range 78.31 m" in console.file.getvalue()


def test_live_restores_the_terminal_after_an_exception_in_the_producer():
    console = terminal()
    dash = LiveDashboard(console)
    with pytest.raises(RuntimeError, match="producer failed"):
        with dash:
            dash.update(dataclasses.replace(example_view(), status="before the crash"))
            raise RuntimeError("producer failed")
    out = console.file.getvalue()
    assert not dash.running
    assert "coopnav-dashboard" not in {t.name for t in threading.enumerate()}
    assert "before the crash" in out
    assert "\x1b[?25l" in out and out.rstrip("\n").endswith("\x1b[?25h")  # cursor back


def test_live_start_and_stop_are_idempotent():
    console = terminal()
    dash = LiveDashboard(console)
    dash.stop()  # never started: nothing to do
    dash.start()
    dash.start()
    assert dash.running
    assert sum(t.name == "coopnav-dashboard" for t in threading.enumerate()) == 1
    dash.stop()
    dash.stop()
    assert not dash.running
    dash.start()  # and again
    dash.update(DashboardView(status="second run"))
    dash.stop()
    assert "second run" in console.file.getvalue()


def test_live_survives_a_render_bug():
    def broken(view):
        raise ValueError("boom")

    console = terminal()
    with LiveDashboard(console, render_fn=broken) as dash:
        dash.update(example_view())
    assert dash.last_error == "ValueError: boom"
    assert "cannot render this view (ValueError: boom)" in console.file.getvalue()


def test_live_on_a_plain_file_prints_the_final_view_once():
    console = Console(file=io.StringIO(), width=100, color_system=None)
    with LiveDashboard(console) as dash:
        for i in range(50):
            dash.update(DashboardView(status=f"plain {i}"))
    out = console.file.getvalue()
    assert "plain 49" in out and out.count(" Status ") == 1 and "\x1b" not in out


def test_live_refuses_a_bad_rate():
    with pytest.raises(ValueError, match="max_hz"):
        LiveDashboard(terminal(), max_hz=0.0)
