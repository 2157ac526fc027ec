"""The keep-out as an invariant: the last word on every step the companion sends, whatever
the strategy.

Two zones (:class:`.keepout.Zone`), both the keep-out radius inflated by the estimate's
uncertainty (the companion's :meth:`~coopnav_mav.core.companion.Companion.keepout_inflation_m`)
and swept over the UAV's predicted track (:mod:`.track`):

* the **reaction** zone, over the UGV's reaction time (a command goes out at the end of
  epoch ``k``, the UGV drives on it through epoch ``k + 1``, the next command can stop it
  only in epoch ``k + 2``) with the track's spread for a UAV that turns or brakes as hard
  as it can meanwhile: a step into it is never sent;
* the **sweep** zone, over the plan's horizon: the UGV stays out of it, or leaves it, so
  that the reaction zone never comes to it faster than it can back away (a UAV coming at
  five metres a second overtakes a UGV driving one).

The rule, given the strategy's step ``x`` from the UGV's reported position ``p``:

1. ``x`` is sent when it is legal (fence, obstacles), outside the reaction zone and either
   outside the sweep zone or no deeper in it than ``p`` (a UGV on its way out);
2. otherwise the UGV holds when ``p`` itself is outside both zones;
3. otherwise it backs away: among the places within a step (a ring of headings and
   fractions of ``d_m``, and staying) that are legal, the one outside the reaction zone
   that is deepest outside the sweep zone (if none is outside the reaction zone, the one
   deepest outside that).

Depth is the zones' clearance (:meth:`.keepout.Zone.clearance`): a lower bound of the
distance, less the radius, to where the estimate's discs and the range both allow the UAV
to be.  Staying is among the places of 3 and wins ties, so a UGV inside a zone moves only to
a place proved clearer than where it stands: away from every place the UAV may be, never
toward one.  Whatever is sent is proved at least as clear as staying or clear outright:
with the truth inside the discs and the range, the true distance stays above the radius,
or (a UGV already inside) above what was proved of staying.
"""

from __future__ import annotations

import numpy as np

from coopnav_mav.core.planner.config import PlannerConfig
from coopnav_mav.core.planner.keepout import Zone
from coopnav_mav.core.planner.motion import RING_FRACTIONS, RING_HEADINGS, fence_ok

TOL_M = 1e-6

_RING = np.concatenate(
    [
        f
        * np.column_stack(
            (
                np.cos(np.arange(RING_HEADINGS) * 2 * np.pi / RING_HEADINGS),
                np.sin(np.arange(RING_HEADINGS) * 2 * np.pi / RING_HEADINGS),
            )
        )
        for f in RING_FRACTIONS
    ]
)


def safe_step(
    cfg: PlannerConfig, pos_ugv_en_m, step_en_m, reaction: Zone, sweep: Zone
) -> tuple[np.ndarray, str]:
    """The step to send ``(2,)`` and why it is not ``step_en_m`` ("" when it is)."""
    p = np.asarray(pos_ugv_en_m, dtype=float)[:2]
    x = np.asarray(step_en_m, dtype=float)[:2]
    both = np.vstack((p, x))
    r_p, r_x = reaction.clearance(both)
    s_p, s_x = sweep.clearance(both)
    legal = bool(np.all(np.isfinite(x))) and bool(fence_ok(cfg, p, x[None, :])[0])
    if legal and r_x >= -TOL_M and (s_x >= -TOL_M or s_x >= s_p - TOL_M):
        return x, ""
    if r_p >= -TOL_M and s_p >= -TOL_M:
        return p.copy(), "keep-out: holding"
    S = np.vstack((p, p + cfg.d_m * _RING))
    ok = np.ones(len(S), dtype=bool)
    ok[1:] = fence_ok(cfg, p, S[1:])
    S = S[ok]
    r, s = reaction.clearance(S), sweep.clearance(S)
    clear = r >= -TOL_M
    best = int(np.argmax(np.where(clear, s, -np.inf))) if clear.any() else int(np.argmax(r))
    if best == 0:  # staying is the safest: no way out is surer than where it stands
        return p.copy(), "keep-out: holding"
    return S[best], "keep-out: backing away"
