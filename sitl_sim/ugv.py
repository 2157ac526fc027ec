"""The UGV: a ground vehicle with ArduPilot-Rover-like GUIDED semantics, stepped per GNSS epoch.

* Modes ``MANUAL`` (no autonomous motion), ``HOLD`` (stays), ``GUIDED`` (drives toward the
  last accepted target).  In-process it starts GUIDED and armed (its driver is the
  operator); ``coopnav-sim`` boots it as the scenario says (:meth:`Ugv.boot`: HOLD and
  disarmed by default, as a Rover).  A ``UgvGoto`` is accepted only in GUIDED and armed (else it is
  counted in ``rejected``); a ``UgvHold`` clears the target in any mode, and so does any
  change to a mode other than GUIDED or a disarm.  A target stays until it is reached or
  replaced, as a Rover's GUIDED position target does (its 3 s timeout applies only to
  heading/rate/steering targets, which this UGV does not take).
* Navigation (:class:`UgvNav`): the UGV knows where it is only through its own navigation
  solution, as a Rover through its EKF; that solution is what it reports (VehicleState,
  the UWB beacon's position) and what it steers on.
* Motion: each GNSS epoch the UGV moves by at most ``max_step_m`` (the paper's 1 m per
  epoch) along the direction from its *estimated* position to the target; its true
  position moves by that step.  It has arrived once ``|target - estimate| <=
  arrive_tol_m`` (horizontal), and then holds until it is given a new target: it does not
  chase the estimate's noise (Rover's ``reached_destination`` latches the same way).  So
  the UGV ends within the tolerance of the target in its own frame, and its true position
  differs from the target by the estimate's error.  Targets are projected onto the ground
  plane (ENU up ignored).  No estimate yet (before the first 3D fix): no motion.
* Obstacles: polygons (ENU east/north, true positions) it cannot enter; a step that would
  cross an edge is cut 1 mm short of it (the UGV stops at the fence rather than sliding
  along it).
* The GCS failsafe (a lost heartbeat) is a link matter, handled by the MAVLink endpoint
  (:mod:`sitl_sim.endpoints.ugv`), which switches the mode to HOLD.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from coopnav_mav.core.enums import UGV_MODES
from coopnav_mav.core.frames import LocalFrame
from coopnav_mav.core.types import UgvGoto, UgvHold
from sitl_sim.scenario import ScenarioError, UgvSpec

FENCE_MARGIN_M = 1e-3
MIN_FIX_TYPE_3D = 3


class UgvNav:
    """The UGV's own navigation solution: its standalone GNSS fix blended with perfect
    wheel odometry, a complementary filter that models what a Rover's EKF (GNSS + IMU +
    wheel odometry) reports, a smooth position whose error is the GNSS error low-passed::

        est_k = est_{k-1} + (true_k - true_{k-1})
                + alpha * (fix_k - (est_{k-1} + true_k - true_{k-1})),
        alpha = 1 - exp(-dt / nav_tau_s)

    i.e. with ``err = est - true`` and ``fix_err = fix - true``:
    ``err_k = (1 - alpha) err_{k-1} + alpha fix_err_k``, a first-order low-pass of the fix
    error (ECEF metres).  It starts at the first 3D fix (``err_0 = fix_err_0``) and carries
    on by odometry alone (``err_k = err_{k-1}``) in epochs without one.  Velocity: the true
    velocity (odometry) plus the error's rate, ``(err_k - err_{k-1}) / dt``.  Accuracy: the
    fix's hacc/vacc (the last fix's in epochs without one) -- deliberately not the
    low-passed sigma, which would hide the slowly varying part of the GNSS error that the
    low-pass keeps.

    ``nav_tau_s = 0`` is the raw fix: position, Doppler velocity and accuracy of the fix,
    the last good one held in epochs without one (the simulator's former behaviour).
    Before the first fix everything is NaN (accuracy inf)."""

    def __init__(self, tau_s: float):
        self.tau_s = float(tau_s)
        self.err_ecef_m: np.ndarray | None = None  # est - true at the last epoch
        self.last_fix: tuple[np.ndarray, np.ndarray, float, float] | None = None
        self.pos_ecef_m: np.ndarray | None = None  # the last estimate

    def alpha(self, dt_s: float) -> float:
        return 1.0 if self.tau_s == 0 else float(-np.expm1(-dt_s / self.tau_s))

    def update(self, dt_s: float, true_pos, true_vel, fix: dict):
        """Estimates for E consecutive epochs: ``(pos (E,3), vel (E,3), hacc (E,),
        vacc (E,))``, ECEF.  ``true_*`` are the UGV's true ECEF position/velocity, ``fix``
        the standalone-fix table (``fix_type``, ``pos_ecef_m``, ``vel_ecef_mps``,
        ``hacc_m``, ``vacc_m``)."""
        true_pos = np.asarray(true_pos, dtype=float)
        true_vel = np.asarray(true_vel, dtype=float)
        E = len(true_pos)
        est = np.full((E, 3), np.nan)
        vest = np.full((E, 3), np.nan)
        hacc = np.full(E, np.inf)
        vacc = np.full(E, np.inf)
        a = self.alpha(dt_s)
        ok = np.asarray(fix["fix_type"]) >= MIN_FIX_TYPE_3D
        for e in range(E):  # a recursion over epochs (a few numbers each)
            if ok[e]:
                self.last_fix = (
                    fix["pos_ecef_m"][e], fix["vel_ecef_mps"][e],
                    float(fix["hacc_m"][e]), float(fix["vacc_m"][e]),
                )  # fmt: skip
            if self.last_fix is None:
                continue
            fpos, fvel, hacc[e], vacc[e] = self.last_fix
            if self.tau_s == 0:
                est[e], vest[e] = fpos, fvel
                continue
            prev = self.err_ecef_m
            if ok[e]:
                fe = fpos - true_pos[e]
                err = fe if prev is None else prev + a * (fe - prev)
            else:
                err = prev
            est[e] = true_pos[e] + err
            vest[e] = true_vel[e] + (0.0 if prev is None else (err - prev) / dt_s)
            self.err_ecef_m = err
        if E and np.all(np.isfinite(est[-1])):
            self.pos_ecef_m = est[-1].copy()
        return est, vest, hacc, vacc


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
        # in-process the driver is the operator and the UGV starts ready (every experiment
        # drives it from its first epoch); coopnav-sim boots it as the scenario says (boot)
        self.mode, self.armed = "GUIDED", True
        self.target_enu_m: np.ndarray | None = None
        self.arrived = False
        self.nav = UgvNav(spec.nav_tau_s)
        self.accepted = 0
        self.rejected = 0

    @property
    def target_ecef_m(self) -> np.ndarray | None:
        return None if self.target_enu_m is None else self.frame.enu2ecef(self.target_enu_m)

    @property
    def nav_pos_ecef_m(self) -> np.ndarray | None:
        """The UGV's own position estimate at the last epoch (None before its first fix)."""
        return self.nav.pos_ecef_m

    @property
    def nav_pos_enu_m(self) -> np.ndarray | None:
        p = self.nav.pos_ecef_m
        return None if p is None else self.frame.ecef2enu(p)

    def boot(self) -> None:
        """The scenario's boot state (``UgvSpec.initial_mode``/``initial_armed``): what
        ``coopnav-sim``'s Rover does when it starts."""
        self.set_mode(self.spec.initial_mode, self.spec.initial_armed)

    def set_mode(self, mode: str, armed: bool) -> None:
        if mode not in UGV_MODES:
            raise ValueError(f"unknown UGV mode {mode!r} (choose from {', '.join(UGV_MODES)})")
        self.mode = mode
        self.armed = bool(armed)
        if mode != "GUIDED" or not armed:
            self.target_enu_m = None

    def apply(self, cmd: UgvGoto | UgvHold) -> bool:
        """Apply one command; True when accepted.  A new target is not reached yet."""
        if isinstance(cmd, UgvHold):
            self.target_enu_m = None
            self.accepted += 1
            return True
        tgt = np.asarray(cmd.target_pos_ecef_m, dtype=float).reshape(3)
        if self.mode != "GUIDED" or not self.armed or not np.all(np.isfinite(tgt)):
            self.rejected += 1
            return False
        enu = self.frame.ecef2enu(tgt)
        self.target_enu_m = np.array([enu[0], enu[1], self.spec.antenna_height_m])
        self.arrived = False
        self.accepted += 1
        return True

    def step(self, dt_s: float) -> None:
        """Move for one GNSS epoch of ``dt_s``, steering on the last estimate."""
        sp = self.spec
        old = self.pos_enu_m.copy()
        est = self.nav_pos_enu_m
        moving = (
            self.mode == "GUIDED"
            and self.armed
            and self.target_enu_m is not None
            and not self.arrived
            and est is not None
        )
        if moving:
            d = self.target_enu_m[:2] - est[:2]
            dist = float(np.hypot(d[0], d[1]))
            if dist <= sp.arrive_tol_m:
                self.arrived = True
            else:
                u = d / dist
                stp = min(sp.max_step_m, dist)
                new = old[:2] + u * stp
                if self.obstacles:
                    s = first_crossing(old[:2], new, self.obstacles)
                    if np.isfinite(s):
                        stp = max(0.0, s * stp - FENCE_MARGIN_M)
                        new = old[:2] + u * stp
                self.pos_enu_m = np.array([new[0], new[1], sp.antenna_height_m])
                if stp > 0:
                    self.heading_rad = float(np.arctan2(u[0], u[1]))
        self.vel_enu_mps = (self.pos_enu_m - old) / dt_s
