"""The paper's Fig. 5 from a walk's arrays: a knee's desired vs actual angle, and its motor
command split into the feed-forward part (inverse dynamics, eq. 4) and the feedback part
(PD and force control, eqs. 6 and 9), with the share of the command that is feed-forward
(``ldog_tools.analysis.metrics.feedforward_share``: Σ|u_ff| / (Σ|u_ff| + Σ|u_fb|)).

Input: the arrays of ``ldog_tools.bringup.batch.WalkRecord`` or an experiment bag (``.npz``, same
names): ``t`` (n,), ``q`` (n, 19), ``q_d`` (n, 12), ``tau`` and ``tau_ff`` (n, 12).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from ldog_tools.analysis.metrics import feedforward_share
from msg_defs import contract
from msg_defs.errors import ConfigError

Q_JOINTS = 7
"""Joint angles start at this index of the free-flyer ``q``."""
TRACKING_ARRAYS = ("t", "q", "q_d", "tau", "tau_ff")


def load_bag(path: Path) -> dict[str, np.ndarray]:
    """An experiment bag's arrays; ConfigError if it is missing or lacks what Fig. 5 needs."""
    try:
        with np.load(path) as f:
            arrays = {k: np.asarray(f[k], dtype=float) for k in f.files}
    except (OSError, ValueError) as exc:
        raise ConfigError(f"bag {path} cannot be read: {exc}") from exc
    missing = [k for k in TRACKING_ARRAYS if k not in arrays]
    if missing:
        raise ConfigError(f"bag {path} lacks arrays {missing}; an ldog_experiment bag has {TRACKING_ARRAYS}")
    return arrays


def tracking_numbers(arrays: Mapping[str, np.ndarray], joint: str) -> dict:
    """Feed-forward shares (all joints, and ``joint``) and ``joint``'s tracking error while the plan runs."""
    j = contract.JOINT_NAMES.index(joint)
    mask = np.all(np.isfinite(arrays["q_d"]), axis=1)
    tau, ff = arrays["tau"][mask], arrays["tau_ff"][mask]
    err = arrays["q"][mask, Q_JOINTS + j] - arrays["q_d"][mask, j]
    return {"joint": joint, "samples": int(mask.sum()),
            "feedforward_share": feedforward_share(ff, tau - ff),
            "feedforward_share_joint": feedforward_share(ff[:, j], tau[:, j] - ff[:, j]),
            "tracking_error_rms_rad": float(np.sqrt(np.mean(err**2))) if err.size else float("nan"),
            "tracking_error_max_rad": float(np.max(np.abs(err))) if err.size else float("nan")}


def plot_tracking(arrays: Mapping[str, np.ndarray], joint: str, path: Path, title: str = "") -> None:
    """Fig. 5: desired vs actual angle (top), command = feed-forward + feedback (bottom)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    j = contract.JOINT_NAMES.index(joint)
    mask = np.all(np.isfinite(arrays["q_d"]), axis=1)
    t = arrays["t"][mask]
    tau, ff = arrays["tau"][mask, j], arrays["tau_ff"][mask, j]
    fig, (a, b) = plt.subplots(2, 1, sharex=True, figsize=(8, 5))
    a.plot(t, arrays["q_d"][mask, j], label="desired")
    a.plot(t, arrays["q"][mask, Q_JOINTS + j], label="actual", alpha=0.8)
    a.set_ylabel(f"{joint} angle (rad)")
    a.legend(loc="upper right")
    b.plot(t, tau, label="total command", color="k", lw=1.0)
    b.plot(t, ff, label="feed-forward (ID)", alpha=0.8)
    b.plot(t, tau - ff, label="feedback (PD + F)", alpha=0.8)
    b.set_xlabel("time (s)")
    b.set_ylabel("torque (N m)")
    b.legend(loc="upper right")
    a.set_title(title or f"Fig. 5: {joint} tracking and motor command")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write_tracking(arrays: Mapping[str, np.ndarray], joint: str, out: Path, title: str = "") -> dict:
    """``tracking.png`` and ``tracking.json`` in ``out``; the numbers."""
    out.mkdir(parents=True, exist_ok=True)
    numbers = tracking_numbers(arrays, joint)
    plot_tracking(arrays, joint, out / "tracking.png", title)
    (out / "tracking.json").write_text(json.dumps(numbers, indent=1) + "\n")
    return numbers
