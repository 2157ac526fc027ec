"""Vectorised choice of the ephemeris record that applies to each (satellite, epoch).

Rule: among a satellite's records whose reference time ``toe`` lies within the record's
half-window of ``t``, take the one with the smallest ``preference * BIG + |t - toe|``
(preference 0 = healthy and of the preferred message type).  The records are laid out as a
padded (satellite x record) matrix once, so a query is a gather, a subtraction and an
``argmin`` along one axis -- no loop over satellites.
"""

from __future__ import annotations

import numpy as np

_PREF_WEIGHT_S = 1e7  # larger than any window, so preference dominates distance


class RecordSelector:
    """Index from (satellite id, epoch) to the applicable record row."""

    def __init__(
        self,
        sat_of_record: tuple[str, ...],
        ref_gps_s: np.ndarray,
        half_window_s: np.ndarray,
        preference: np.ndarray,
    ) -> None:
        self.sat_ids: tuple[str, ...] = tuple(sorted(set(sat_of_record), key=_sat_sort_key))
        self.index = {s: i for i, s in enumerate(self.sat_ids)}
        n_sat = len(self.sat_ids)
        rows_of: list[list[int]] = [[] for _ in range(n_sat)]
        for k, s in enumerate(sat_of_record):
            rows_of[self.index[s]].append(k)
        width = max((len(r) for r in rows_of), default=0)
        self._rows = np.full((n_sat, max(width, 1)), -1, dtype=np.int64)
        for i, r in enumerate(rows_of):
            self._rows[i, : len(r)] = r
        pad = self._rows < 0
        take = np.where(pad, 0, self._rows)
        ref = np.asarray(ref_gps_s, dtype=float)
        self._ref = np.where(pad, np.inf, ref[take] if len(ref) else np.inf)
        hw = np.asarray(half_window_s, dtype=float)
        self._half = np.where(pad, -1.0, hw[take] if len(hw) else -1.0)
        pref = np.asarray(preference, dtype=float)
        self._pref = np.where(pad, 0.0, pref[take] if len(pref) else 0.0)
        if len(ref):
            self.coverage: tuple[float, float] = (
                float(np.min(ref - hw)),
                float(np.max(ref + hw)),
            )
        else:
            self.coverage = (np.nan, np.nan)

    def select(self, sat_idx: np.ndarray, t_gps_s: np.ndarray) -> np.ndarray:
        """Record row per query (-1 where none applies); ``sat_idx`` -1 means unknown."""
        out = np.full(len(sat_idx), -1, dtype=np.int64)
        known = np.flatnonzero(sat_idx >= 0)
        if not len(known) or not len(self.sat_ids):
            return out
        s = sat_idx[known]
        d = np.abs(t_gps_s[known, None] - self._ref[s])
        ok = d <= self._half[s]
        score = np.where(ok, d + _PREF_WEIGHT_S * self._pref[s], np.inf)
        j = np.argmin(score, axis=1)
        best = score[np.arange(len(s)), j]
        rows = self._rows[s, j]
        out[known] = np.where(np.isfinite(best), rows, -1)
        return out


def _sat_sort_key(sat_id: str) -> tuple[int, str, int]:
    order = "GRECJIS"
    sysl = sat_id[0]
    return (order.index(sysl) if sysl in order else len(order), sysl, int(sat_id[1:]))
