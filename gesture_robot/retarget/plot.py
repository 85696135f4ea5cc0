"""A picture of retargeted joint traces against the robot's limits (for people, not tests)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def plot_joint_traces(path: str | Path, angles: np.ndarray, human_angles: np.ndarray, joint_names: tuple[str, ...],
                      fps: float, pos_min: np.ndarray, pos_max: np.ndarray, title: str = "",
                      commanded: np.ndarray | None = None, control_rate_hz: float = 100.0) -> None:
    """One panel per joint: robot angle (solid), raw human angle (dashed), limits (red), over time.

    `angles`, `human_angles` (T, n) rad; `pos_min`, `pos_max` (n,); `commanded` (cycles, n) at
    `control_rate_hz`, when given, is drawn too (what the safety layer sends). Writes a PNG.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(joint_names)
    cols = 2
    rows = (n + cols - 1) // cols
    seconds = np.arange(angles.shape[0]) / fps
    fig, axes = plt.subplots(rows, cols, figsize=(12, 1.9 * rows), sharex=True, squeeze=False)
    for i, name in enumerate(joint_names):
        ax = axes[i // cols][i % cols]
        ax.axhspan(pos_min[i], pos_max[i], color="0.93", zorder=0)
        ax.axhline(pos_min[i], color="tab:red", lw=0.8)
        ax.axhline(pos_max[i], color="tab:red", lw=0.8)
        ax.plot(seconds, human_angles[:, i], "--", color="0.5", lw=0.9, label="human (IK)")
        ax.plot(seconds, angles[:, i], color="tab:blue", lw=1.3, label="robot")
        if commanded is not None:
            ax.plot(np.arange(commanded.shape[0]) / control_rate_hz, commanded[:, i], color="tab:orange", lw=0.9,
                    label="commanded (limited)")
        ax.set_ylabel(f"{name}\nrad", fontsize=8)
        ax.tick_params(labelsize=7)
    for j in range(n, rows * cols):
        axes[j // cols][j % cols].axis("off")
    for ax in axes[-1]:
        ax.set_xlabel("time (s)", fontsize=8)
    axes[0][0].legend(fontsize=7, loc="upper right")
    fig.suptitle(title or "retargeted joint angles (grey band: robot limits)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
