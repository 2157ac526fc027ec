"""The UGV: a ground vehicle with ArduPilot-Rover-like GUIDED semantics, stepped per GNSS epoch.

* Modes ``MANUAL`` (no autonomous motion), ``HOLD`` (stays), ``GUIDED`` (drives toward the
  last accepted target).  A ``UgvGoto`` is accepted only in GUIDED and armed (else it is
  counted in ``rejected``); a ``UgvHold`` clears the target in any mode.
* Motion: each GNSS epoch the UGV moves straight toward its target by at most
  ``max_step_m`` (the paper's 1 m per epoch); it holds on arrival (within
  ``arrive_tol_m``).  Targets are projected onto the ground plane (ENU up ignored).
* Failsafe: when no command has arrived for ``failsafe_timeout_s`` it drops the target and
  holds (the mode stays GUIDED so that the next command resumes); ``failsafes`` counts it.
* Obstacles: polygons (ENU east/north) it cannot enter; a step that would cross an edge is
  cut 1 mm short of it (the UGV stops at the fence rather than sliding along it).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from coopnav_mav.core.enums import UGV_MODES
from coopnav_mav.core.frames import LocalFrame
from coopnav_mav.core.types import UgvGoto, UgvHold
from sitl_sim.scenario import ScenarioError, UgvSpec

FENCE_MARGIN_M = 1e-3


def point_in_polygons(p_en_m, polygons: Sequence[np.ndarray]) -> np.ndarray:
    """Even-odd rule: True where points ``(N, 2)`` lie inside any polygon."""
    p = np.atleast_2d(np.asarray(p_en_m, dtype=float))
    inside = np.zeros(len(p), dtype=bool)
    for poly in polygons:
        v = np.asarray(poly, dtype=float)
        w = np.roll(v, -1, axis=0)
        x, y = p[:, 0:1], p[:, 1:2]
        straddle = (v[:, 1] > y) != (w[:, 1] > y)
        with np.errstate(divide="ignore", invalid="ignore"):
            xc = v[:, 0] + (y - v[:, 1]) * (w[:, 0] - v[:, 0]) / (w[:, 1] - v[:, 1])
        hits = np.sum(straddle & (x < xc), axis=1)
        inside |= hits % 2 == 1
    return inside


def first_crossing(a_en_m, b_en_m, polygons: Sequence[np.ndarray]) -> float:
    """Smallest segment parameter in [0, 1] where ``a -> b`` meets a polygon edge (inf: none)."""
    a = np.asarray(a_en_m, dtype=float)
    d = np.asarray(b_en_m, dtype=float) - a
    best = np.inf
    for poly in polygons:
        v = np.asarray(poly, dtype=float)
        e = np.roll(v, -1, axis=0) - v
        den = d[0] * e[:, 1] - d[1] * e[:, 0]
        av = v - a
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (av[:, 0] * e[:, 1] - av[:, 1] * e[:, 0]) / den
            r = (av[:, 0] * d[1] - av[:, 1] * d[0]) / den
        ok = (den != 0) & (s >= 0) & (s <= 1) & (r >= 0) & (r <= 1)
        if np.any(ok):
            best = min(best, float(np.min(s[ok])))
    return best


class Ugv:
    """The UGV's state and command handling (module docstring).  ENU metres at ground."""

    def __init__(self, spec: UgvSpec, frame: LocalFrame, obstacles: Sequence[Sequence] = ()):
        self.spec = spec
        self.frame = frame
        self.obstacles = [np.asarray(p, dtype=float) for p in obstacles]
        start = np.asarray(spec.start_enu_m if spec.start_enu_m is not None else (0.0, 0.0), float)
        if self.obstacles and point_in_polygons(start, self.obstacles)[0]:
            raise ScenarioError(f"ugv.start_enu_m {tuple(start)} is inside an obstacle")
        self.pos_enu_m = np.array([start[0], start[1], spec.antenna_height_m])
        self.vel_enu_mps = np.zeros(3)
        self.heading_rad = 0.0
        self.mode = spec.initial_mode
        self.armed = bool(spec.initial_armed)
        self.target_enu_m: np.ndarray | None = None
        self.last_cmd_t_gps_s: float | None = None
        self.accepted = 0
        self.rejected = 0
        self.failsafes = 0

    @property
    def target_ecef_m(self) -> np.ndarray | None:
        return None if self.target_enu_m is None else self.frame.enu2ecef(self.target_enu_m)

    def set_mode(self, mode: str, armed: bool) -> None:
        if mode not in UGV_MODES:
            raise ValueError(f"unknown UGV mode {mode!r} (choose from {', '.join(UGV_MODES)})")
        self.mode = mode
        self.armed = bool(armed)
        if mode != "GUIDED" or not armed:
            self.target_enu_m = None

    def apply(self, cmd: UgvGoto | UgvHold, t_gps_s: float) -> bool:
        """Apply one command; True when accepted."""
        if isinstance(cmd, UgvHold):
            self.target_enu_m = None
            self.last_cmd_t_gps_s = t_gps_s
            self.accepted += 1
            return True
        tgt = np.asarray(cmd.target_pos_ecef_m, dtype=float).reshape(3)
        if self.mode != "GUIDED" or not self.armed or not np.all(np.isfinite(tgt)):
            self.rejected += 1
            return False
        enu = self.frame.ecef2enu(tgt)
        self.target_enu_m = np.array([enu[0], enu[1], self.spec.antenna_height_m])
        self.last_cmd_t_gps_s = t_gps_s
        self.accepted += 1
        return True

    def step(self, t_gps_s: float, dt_s: float) -> None:
        """Move for one GNSS epoch ending at ``t_gps_s``."""
        sp = self.spec
        if (
            self.target_enu_m is not None
            and self.last_cmd_t_gps_s is not None
            and t_gps_s - self.last_cmd_t_gps_s > sp.failsafe_timeout_s
        ):
            self.target_enu_m = None
            self.failsafes += 1
        moving = self.mode == "GUIDED" and self.armed and self.target_enu_m is not None
        old = self.pos_enu_m.copy()
        if moving:
            d = self.target_enu_m[:2] - old[:2]
            dist = float(np.hypot(d[0], d[1]))
            if dist > sp.arrive_tol_m:
                stp = min(sp.max_step_m, dist)
                new = old[:2] + d / dist * stp
                if self.obstacles:
                    s = first_crossing(old[:2], new, self.obstacles)
                    if np.isfinite(s):
                        stp = max(0.0, s * stp - FENCE_MARGIN_M)
                        new = old[:2] + d / dist * stp
                self.pos_enu_m = np.array([new[0], new[1], sp.antenna_height_m])
                if stp > 0:
                    self.heading_rad = float(np.arctan2(d[0], d[1]))
        self.vel_enu_mps = (self.pos_enu_m - old) / dt_s
