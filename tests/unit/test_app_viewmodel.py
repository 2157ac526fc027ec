"""The companion's state as the dashboard's view: plain values in the companion's ENU
frame, the error against truth beside the sigma, C/N0 from the epoch, the keep-out
clearance, the histories; and the pure renderer draws it."""

from __future__ import annotations

import io
import math

import numpy as np
import pytest
from rich.console import Console

from coopnav_mav.app.config import companion_config
from coopnav_mav.app.viewmodel import ViewBuilder
from coopnav_mav.core.feed import CompanionFeed, drive
from coopnav_mav.core.types import UgvGoto, UgvHold
from coopnav_mav.ui.dashboard import render
from coopnav_mav.ui.view import LinkView


@pytest.fixture(scope="module")
def run():
    """Twelve epochs of the building scenario through the companion, views built at each."""
    from sitl_sim.scenario import load_scenario
    from sitl_sim.world import World

    sc = load_scenario("building", seed=4, duration_s=12.0)
    w, feed, vb = (
        World(sc, 4),
        CompanionFeed(companion_config(differential="auto")),
        ViewBuilder("feasible"),
    )
    comp = feed.companion
    views = []
    for ep in drive(feed, (w.step() for _ in range(w.n_ticks))):
        for o in ep.outputs:
            if isinstance(o, UgvGoto | UgvHold):
                w.command(o)
        views.append(vb.build(comp, epoch=comp.epoch, links=(LinkView("UAV", 130.0),),
                              ugv_mode="GUIDED", ugv_armed=True, status="running",
                              elapsed_s=float(len(views)), truth=feed.truth["uav"]))  # fmt: skip
    epoch = comp.epoch
    return comp, epoch, views, feed.truth["uav"]


def test_the_view_holds_plain_values_in_the_companions_frame(run):
    comp, epoch, views, truth = run
    v = views[-1]
    sol, frame = comp.last_solution, comp.frame
    np.testing.assert_allclose(v.uav.pos_enu_m, frame.ecef2enu(sol.pos_ecef_m), rtol=0, atol=1e-9)
    err = frame.ecef2enu(sol.pos_ecef_m) - frame.ecef2enu(truth.pos_ecef_m)
    np.testing.assert_allclose(v.uav.err_enu_m, err, rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.square(v.uav.sigma_enu_m), np.diag(sol.pos_cov_enu_m2),
                               rtol=1e-12, atol=0)  # fmt: skip
    assert all(isinstance(x, float) for x in v.uav.pos_enu_m)
    cn0 = dict(zip(epoch.sat_ids, epoch.cn0_dbhz.tolist(), strict=True))
    assert v.sats and all(s.cn0_dbhz == cn0[s.sat_id] for s in v.sats)
    assert {s.state for s in v.sats} <= {"used", "gated", "unused"}
    ugv = frame.ecef2enu(comp.ugv.pos_ecef_m)
    radius = comp.last_status.keepout_radius_m
    assert v.keepout_radius_m == radius
    clear = math.hypot(ugv[0] - v.uav.pos_enu_m[0], ugv[1] - v.uav.pos_enu_m[1]) - radius
    assert v.ugv.keepout_clearance_m == pytest.approx(clear, abs=1e-9)
    assert v.ugv.target_enu_m is not None and v.ugv.mode == "GUIDED"
    assert len(v.dop.pdop_aug_history) == len(views) and len(v.ugv.path_enu_m) == len(views)
    assert v.health.initialised and not v.health.stale and v.strategy == "feasible"


def test_the_renderer_draws_it(run):
    _comp, _epoch, views, _truth = run
    console = Console(file=io.StringIO(), width=120, height=40, color_system=None)
    console.print(render(views[-1]))
    text = console.file.getvalue()
    for title in ("Status", "Map", "UAV estimate", "PDOP", "UWB", "UGV", "Satellites", "Links"):
        assert title in text
    assert "GUIDED" in text and "feasible" in text and "UTC" in text


def test_the_flight_clock_starts_at_the_first_solution_and_unknown_ugv_says_so(run):
    _comp, _epoch, views, _truth = run
    first = next(v for v in views if math.isfinite(v.t_gps_s))
    assert first.flight_s == 0.0
    assert views[-1].flight_s == pytest.approx(views[-1].t_gps_s - first.t_gps_s, abs=0)
    vb = ViewBuilder()
    v = vb.build(_comp, epoch=None, links=(), ugv_mode="", ugv_armed=None, status="",
                 elapsed_s=0.0, site="building at somewhere")  # fmt: skip
    assert v.ugv.armed is None and v.ugv.mode == "" and v.site == "building at somewhere"


def test_the_health_says_how_consistent_the_filter_is_against_the_truth(run):
    """Both ways: mean|e|^2 / mean tr(P) over the last minute, the word it gives."""
    from coopnav_mav.core.consistency import RATIO_RANGE

    comp, _epoch, views, _truth = run
    h = views[-1].health
    assert math.isfinite(h.nees_mean) and math.isfinite(h.nees_ratio)
    lo, hi = RATIO_RANGE
    want = "consistent" if lo <= h.nees_ratio <= hi else None
    assert h.consistency == want or (h.consistency == "over-cautious") == (h.nees_ratio < lo)
    assert math.isnan(views[0].health.nees_ratio) is False  # the first epoch scored already
    vb = ViewBuilder()  # no truth: nothing claimed
    v = vb.build(comp, epoch=None, links=(), ugv_mode="", ugv_armed=False, status="", elapsed_s=0.0)
    assert v.health.consistency == "" and math.isnan(v.health.nees_mean)


def test_the_view_carries_the_solutions_relative_solution(run):
    """With the differential filter on, the building's double differences
    from the first epoch (float there), and the view shows the solution's own figures."""
    comp, _, views, _ = run
    sol = comp.last_solution
    assert comp.cfg.nav.differential == "auto" and sol.fix_state in ("float", "fixed")
    r = views[-1].rtk
    assert (r.fix_state, r.fixed_count) == (sol.fix_state, sol.fixed_count)
    np.testing.assert_array_equal(r.baseline_enu_m, sol.baseline_enu_m)
    assert r.ratio == sol.fix_ratio or (math.isnan(r.ratio) and math.isnan(sol.fix_ratio))
