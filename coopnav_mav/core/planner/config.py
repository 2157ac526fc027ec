"""Planner configuration and result types (frozen; defaults are the paper's values).

Frames and units: every position is in one local ENU frame (metres) that the caller fixes
(``frames.LocalFrame``); the UGV's up coordinate is the ground, the UAV flies above it.
The UGV moves at most ``d_m`` per planning step (one GNSS epoch in the paper).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from coopnav_mav.core.enums import DEFAULT_STRATEGY, PLANNER_STRATEGIES
from coopnav_mav.core.sensor_specs import GnssNoiseSpec, UwbSpec

OBJECTIVES = ("pdop", "weighted-pdop", "covariance", "filter")
DEFAULT_OBJECTIVE = {"feasible": "filter"}
"""Each strategy's objective when none is named (``pdop``, the paper's, for the others)."""

_GNSS = GnssNoiseSpec()
DEFAULT_SIGMA_URE_M = _GNSS.ure_m
"""User range error of the paper's challenged sky: code noise, the 8 m zero-elevation
multipath at 45 deg and the broadcast orbit/clock error (SISRE) in quadrature (~5.7 m)."""

DEFAULT_SIGMA_UWB_M = UwbSpec().filter_sigma_m
"""The UWB range sigma the paper's filter assumes (5 cm)."""


DEFAULT_ANCHOR_WHITE_M = 0.3
"""The UGV's epoch-to-epoch position noise: open-sky code noise (~0.3-0.5 m) times a PDOP
near 2, low-passed by a Rover-like navigation filter (5 s against 1 s epochs keeps about
a tenth of the variance): about 0.3 m per axis."""


def _is_number(value) -> bool:
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool)


def _positive(name: str, value: float, allow_zero: bool = False) -> None:
    ok = _is_number(value) and math.isfinite(value) and (value >= 0 if allow_zero else value > 0)
    if not ok:
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"planner: {name} must be finite and {bound} (got {value!r})")


@dataclass(frozen=True, slots=True, eq=False)
class PlannerConfig:
    """How the UGV chooses its next position.

    * ``strategy``: ``greedy`` (paper 3.3.1), ``regional`` (paper 3.3.2), ``feasible`` (ours:
      the best position the UGV can really reach; the default).
    * ``objective``: ``pdop`` (the paper: UWB row weighted like a satellite),
      ``weighted-pdop`` (UWB row weighted by ``sigma_URE / sigma_uwb``), ``covariance``
      (trace of the filter's position covariance after the range update, m^2), ``filter``
      (the same with the anchor's own error, the linearisation penalty and the change of
      line of sight: :mod:`.information`); None (the default): ``filter`` for
      ``feasible``, ``pdop`` (the paper's) for the others.
    * ``d_m``: largest move per step; ``n_headings``: greedy candidates on [0, 2 pi).
    * ``grid_size_m``/``grid_step_m``: the regional grid, centred on the UAV.
    * ``keepout_radius_m``: no UGV within this horizontal distance of the UAV's best-known
      position (0 disables it).
    * ``geofence_enu_m``: polygon ``(N, 2)`` (east, north) the UGV must stay inside, or None.
    * ``uwb_sigma_ratio``: ``sigma_uwb / sigma_URE`` for ``weighted-pdop``; None derives it
      from ``plan_step``'s ``sigma_uwb_m`` and ``sigma_ure_m``.
    * ``sigma_ure_m``: user range error; also scales the GNSS-only covariance the
      ``covariance`` objective falls back on when no filter covariance is given.
    * ``horizon_s``: ``feasible``'s receding horizon (30-120 s: shorter sees no further
      than the next corner of the zone, longer plans on a prediction of the UAV and of the
      errors that no longer holds), sampled every ``horizon_step_s``; the UGV can reach
      ``horizon_s * d_m / epoch_s`` metres of path in it.  ``feasible_step_m``: the spacing
      of its grid of places (:mod:`.reach`).
    * ``epoch_s``: the planning period (one GNSS epoch); ``d_m / epoch_s`` is the UGV's speed.
    * ``max_turn_rate_dps``: the UGV turns in place at most this fast (a plan pays for its
      turns in time).
    * ``obstacles_enu_m``: polygons ``(N, 2)`` (a map's building footprints) the UGV keeps
      out of by ``obstacle_margin_m`` (its own navigation error and a cell's half-diagonal).
    * ``anchor_white_m``: for ``filter``, the part of the UGV's reported-position error that
      changes from one range to the next (per axis, m; :data:`DEFAULT_ANCHOR_WHITE_M`).
    * ``uav_error_tau_s``, ``anchor_error_tau_s``: the correlation times the horizon's
      information assumes for the UAV's GNSS error (the multipath's) and the anchor's
      (:func:`.information.horizon_trace`); ``ranges_per_s`` the UWB rate, ``max_range_m``
      the radio's range.
    * ``feasible_min_gain``: ``feasible`` stays where it is unless its plan's predicted
      value beats staying's by more than this share of staying's (0, the default: it
      always moves to the best).  The horizon's prediction separates places by a few per
      cent where the filter's real errors differ by tens of per cent either way; but at
      0.05 the UGV barely drove (1-31 m in 300 s on six of ten seeds) and flew no better
      than parked, so the default leaves the choice to the objective.
    * ``feasible_commit``: ``feasible`` keeps its previous target unless the best candidate
      beats it by more than this share of the best's gain over staying (0: no commitment).
    """

    strategy: str = DEFAULT_STRATEGY
    objective: str | None = None
    d_m: float = 1.0
    n_headings: int = 10
    grid_size_m: float = 50.0
    grid_step_m: float = 1.0
    keepout_radius_m: float = 70.0
    geofence_enu_m: np.ndarray | None = None
    uwb_sigma_ratio: float | None = None
    sigma_ure_m: float = DEFAULT_SIGMA_URE_M
    horizon_s: float = 60.0
    horizon_step_s: float = 5.0
    feasible_step_m: float = 3.0
    epoch_s: float = 1.0
    max_turn_rate_dps: float = 45.0
    obstacles_enu_m: tuple[np.ndarray, ...] | None = None
    obstacle_margin_m: float = 3.0
    anchor_white_m: float = DEFAULT_ANCHOR_WHITE_M
    uav_error_tau_s: float = 120.0
    anchor_error_tau_s: float = 120.0
    ranges_per_s: float = 1.0
    max_range_m: float = 500.0
    feasible_commit: float = 0.2
    feasible_min_gain: float = 0.0

    def __post_init__(self) -> None:
        if self.strategy not in PLANNER_STRATEGIES:
            raise ValueError(
                f"planner: unknown strategy {self.strategy!r} "
                f"(choose from {', '.join(PLANNER_STRATEGIES)})"
            )
        if self.objective is None:
            object.__setattr__(self, "objective", DEFAULT_OBJECTIVE.get(self.strategy, "pdop"))
        if self.objective not in OBJECTIVES:
            raise ValueError(
                f"planner: unknown objective {self.objective!r} "
                f"(choose from {', '.join(OBJECTIVES)})"
            )
        _positive("d_m", self.d_m)
        _positive("grid_size_m", self.grid_size_m)
        _positive("grid_step_m", self.grid_step_m)
        _positive("keepout_radius_m", self.keepout_radius_m, allow_zero=True)
        _positive("sigma_ure_m", self.sigma_ure_m)
        _positive("feasible_step_m", self.feasible_step_m)
        for name in ("horizon_s", "horizon_step_s", "epoch_s", "max_turn_rate_dps",
                     "uav_error_tau_s", "anchor_error_tau_s", "max_range_m"):  # fmt: skip
            _positive(name, getattr(self, name))
        _positive("obstacle_margin_m", self.obstacle_margin_m, allow_zero=True)
        _positive("ranges_per_s", self.ranges_per_s, allow_zero=True)
        if self.horizon_step_s > self.horizon_s:
            raise ValueError("planner: horizon_step_s must not exceed horizon_s")
        _positive("anchor_white_m", self.anchor_white_m, allow_zero=True)
        _positive("feasible_commit", self.feasible_commit, allow_zero=True)
        _positive("feasible_min_gain", self.feasible_min_gain, allow_zero=True)
        if self.grid_step_m > self.grid_size_m:
            raise ValueError("planner: grid_step_m must not exceed grid_size_m")
        if (
            not _is_number(self.n_headings)
            or self.n_headings != int(self.n_headings)
            or self.n_headings < 1
        ):
            raise ValueError(f"planner: n_headings must be an integer >= 1 ({self.n_headings!r})")
        if self.uwb_sigma_ratio is not None:
            _positive("uwb_sigma_ratio", self.uwb_sigma_ratio)
        if self.geofence_enu_m is not None:
            poly = np.array(self.geofence_enu_m, dtype=float)
            if poly.ndim != 2 or poly.shape[1] != 2 or poly.shape[0] < 3:
                raise ValueError("planner: geofence_enu_m must be an (N >= 3, 2) polygon")
            if not np.all(np.isfinite(poly)):
                raise ValueError("planner: geofence_enu_m has non-finite vertices")
            poly.setflags(write=False)
            object.__setattr__(self, "geofence_enu_m", poly)
        if self.obstacles_enu_m is not None:
            object.__setattr__(self, "obstacles_enu_m", _polygons(self.obstacles_enu_m))

    @property
    def speed_mps(self) -> float:
        """The UGV's speed: ``d_m`` per planning period."""
        return self.d_m / self.epoch_s

    @property
    def reach_m(self) -> float:
        """The path length the UGV covers over the horizon."""
        return self.speed_mps * self.horizon_s

    def weighted_ratio(self, sigma_uwb_m: float) -> float:
        """``sigma_uwb / sigma_URE`` used by the ``weighted-pdop`` objective."""
        if self.uwb_sigma_ratio is not None:
            return float(self.uwb_sigma_ratio)
        _positive("sigma_uwb_m", sigma_uwb_m)
        return float(sigma_uwb_m) / self.sigma_ure_m


def _polygons(value) -> tuple[np.ndarray, ...]:
    out = []
    for i, p in enumerate(value):
        poly = np.array(p, dtype=float)
        if poly.ndim != 2 or poly.shape[1] != 2 or poly.shape[0] < 3:
            raise ValueError(f"planner: obstacles_enu_m[{i}] must be an (N >= 3, 2) polygon")
        if not np.all(np.isfinite(poly)):
            raise ValueError(f"planner: obstacles_enu_m[{i}] has non-finite vertices")
        poly.setflags(write=False)
        out.append(poly)
    return tuple(out)


@dataclass(frozen=True, slots=True, eq=False)
class PlanResult:
    """One planning step.

    ``objective_value`` is the objective at ``target_enu_m`` (the candidate the strategy
    chose), ``objective_next`` at the position actually commanded and ``objective_now`` at
    the UGV's current position (all: lower is better; PDOP is unitless, ``covariance`` is
    m^2; inf where the geometry is singular; for ``feasible`` with a horizon,
    ``objective_value`` and ``candidate_values`` are means over the horizon).  ``candidates_enu_m``/``candidate_values`` are
    what the strategy evaluated (``(M, 3)``, ``(M,)``).  ``reason`` says why the commanded
    position differs from the plain step (keep-out, geofence, no usable candidate...)."""

    next_pos_ugv_enu_m: np.ndarray
    target_enu_m: np.ndarray
    objective_value: float
    objective_next: float
    objective_now: float
    candidates_enu_m: np.ndarray
    candidate_values: np.ndarray
    strategy: str
    objective: str
    reason: str = ""
    plan_enu_m: np.ndarray | None = None  # (J, 3) feasible: where the plan has the UGV
    # at each sample of the horizon (the next step first)
