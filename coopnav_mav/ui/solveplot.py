"""The figure of ``coopnav solve``: E/N/U about the mean against time, with the filter's
3-sigma (matplotlib, Agg; a pure function of its arrays)."""

from __future__ import annotations

import numpy as np


def plot_solution(
    path: str, t_s: np.ndarray, enu_m: np.ndarray, sigma_enu_m: np.ndarray, title: str
) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 6), dpi=120)
    FigureCanvasAgg(fig)
    mean = enu_m.mean(axis=0)
    for k, name in enumerate(("East", "North", "Up")):
        ax = fig.add_subplot(3, 1, k + 1)
        d = enu_m[:, k] - mean[k]
        ax.plot(t_s, d, lw=1.0, label=f"{name} about the mean")
        ax.fill_between(
            t_s, -3 * sigma_enu_m[:, k], 3 * sigma_enu_m[:, k], alpha=0.2, label="filter 3-sigma"
        )
        ax.set_ylabel(f"{name} (m)")
        ax.grid(alpha=0.3)
        if k == 0:
            ax.set_title(title)
            ax.legend(loc="upper right", fontsize=7)
    fig.axes[-1].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(path)
