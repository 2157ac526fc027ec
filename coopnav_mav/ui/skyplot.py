"""Sky plot with the mask profile, and the UGV-grid heat map of augmented PDOP."""

from __future__ import annotations

import numpy as np

from coopnav_mav.core.masks import Mask
from coopnav_mav.core.skyview import SkyView


def sky_axes(fig, position: tuple[int, int, int], mask: Mask | None):
    """A polar sky axes (north up, azimuth clockwise, radius = zenith angle in degrees) with
    the area below ``mask`` shaded grey; shared by :func:`plot_sky` and the replay report."""
    ax = fig.add_subplot(*position, projection="polar")
    ax.set_theta_zero_location("N")
    ax.set_theta_direction(-1)
    if mask is not None:
        az_deg, el_min_deg = mask.profile_deg(1.0)
        th = np.radians(np.append(az_deg, 360.0))
        r_mask = 90.0 - np.append(el_min_deg, el_min_deg[0])
        ax.fill_between(th, r_mask, 90.0, color="0.8", label=f"masked ({mask.name})")
    ax.set_rlim(0, 90)
    ax.set_rticks([0, 30, 60, 90])
    ax.set_yticklabels(["90", "60", "30", "0"])
    return ax


def plot_sky(view: SkyView, mask: Mask, path: str, title: str = "") -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ncols = 2 if view.grid is not None else 1
    fig = plt.figure(figsize=(5.5 * ncols, 5.0))
    ax = sky_axes(fig, (1, ncols, 1), mask)
    zen = 90.0 - np.degrees(view.el_rad)
    for used, colour, label in ((True, "tab:blue", "in view"), (False, "tab:red", "blocked")):
        sel = view.in_view == used
        ax.scatter(view.az_rad[sel], zen[sel], c=colour, s=40, label=label, zorder=3)
    for sid, a, z in zip(view.sat_ids, view.az_rad, zen, strict=True):
        ax.annotate(sid, (a, z), fontsize=7, xytext=(3, 3), textcoords="offset points")
    ax.set_title(f"Sky, PDOP {view.dop.pdop:.2f}" if view.dop.ok else "Sky (no fix geometry)")
    ax.legend(loc="lower left", fontsize=7, bbox_to_anchor=(-0.15, -0.12))
    if view.grid is not None:
        g = view.grid
        n = int(round(np.sqrt(len(g.pdop))))
        ax2 = fig.add_subplot(1, 2, 2)
        half = g.size_m / 2
        im = ax2.imshow(
            g.pdop.reshape(n, n),
            origin="lower",
            extent=(-half, half, -half, half),
            cmap="viridis_r",
        )
        best = g.pos_enu_m[g.best_index]
        ax2.plot(best[0], best[1], "r*", ms=12, label=f"best {g.pdop[g.best_index]:.2f}")
        ax2.plot(0, 0, "k^", label="UAV")
        ax2.set_xlabel("east (m)")
        ax2.set_ylabel("north (m)")
        ax2.set_title("UWB-augmented PDOP by UGV position")
        ax2.legend(fontsize=7)
        fig.colorbar(im, ax=ax2, label="PDOP")
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
