"""A picture like the paper's Fig. 3: footholds, support diagonals, DCO/SI/SO and the COG path."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ldog_common.walk_plan import WalkPlan
from msg_defs import contract
from msg_defs.height_map import HeightMap

PATH_SAMPLES = 2000
FIG_SIZE = (10.0, 4.0)
DPI = 120
LEG_COLOURS = {"lf": "tab:red", "lh": "tab:orange", "rf": "tab:blue", "rh": "tab:cyan"}


def plot_plan(plan: WalkPlan, path: str | Path, height_map: HeightMap | None = None) -> None:
    """Write a top view of ``plan`` to ``path`` (PNG), optionally over the height map."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=FIG_SIZE)
    if height_map is not None:
        extent = (height_map.x0, height_map.x_max, height_map.y0, height_map.y_max)
        im = ax.imshow(height_map.heights.T, origin="lower", extent=extent, cmap="Greys", alpha=0.6)
        fig.colorbar(im, ax=ax, label="terrain height (m)")
    feet = plan.initial_footholds.copy()
    for i, leg in enumerate(contract.LEGS):
        ax.plot(*feet[i, :2], "s", color=LEG_COLOURS[leg], ms=5)
    for k, step in enumerate(plan.steps):
        i = contract.LEGS.index(step.leg)
        feet[i] = step.target
        ax.plot(*step.target[:2], "o", color=LEG_COLOURS[step.leg], ms=4)
        if step.leg.endswith("h") and k + 1 < len(plan.steps):  # IH'-CF: the pair's forward limit
            cf = contract.LEGS.index(("r" if step.leg[0] == "l" else "l") + "f")
            ax.plot([feet[i, 0], feet[cf, 0]], [feet[i, 1], feet[cf, 1]], "-", color="tab:red", lw=0.6, alpha=0.6)
    t = np.linspace(0.0, plan.duration, PATH_SAMPLES)
    cog = plan.cog.evaluate(t)
    ax.plot(cog[:, 0], cog[:, 1], "k-", lw=1.2, label="COG")
    if len(plan.dco):
        ax.plot(plan.dco[:, 0], plan.dco[:, 1], "*", color="gold", mec="k", ms=9, label="DCO")
    if len(plan.si):
        ax.plot(plan.si[:, 0], plan.si[:, 1], "^", color="tab:green", ms=5, label="SI")
        ax.plot(plan.so[:, 0], plan.so[:, 1], "v", color="tab:purple", ms=5, label="SO")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{plan.planner} planner: {len(plan.steps)} steps, {plan.duration:.1f} s")
    ax.legend(loc="upper right", fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
