"""A picture of retargeted joint traces against the robot's limits (for people, not tests)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gesture_robot.retarget.motion_file import JointTraces


def plot_joint_traces(path: str | Path, traces: JointTraces, title: str = "") -> None:
    """One panel per joint: robot angle (solid), raw human angle (dashed), limits (red), over time.

    Every panel spans the joint's whole range, so a reader sees at a glance how much of it the
    gestures use and how close they come to a limit. The traces' `commanded`, where they have it,
    is drawn too (what the safety layer sends). Writes a PNG.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.artist import Artist
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    angles, human_angles, joint_names = traces.angles, traces.human_angles, traces.joint_names
    pos_min, pos_max = traces.pos_min, traces.pos_max
    commanded_trace = _commanded_trace(traces.commanded, traces.control_period_s)
    n = len(joint_names)
    cols = 2
    rows = (n + cols - 1) // cols
    seconds = np.arange(angles.shape[0]) / traces.fps
    fig, axes = plt.subplots(rows, cols, figsize=(12, 1.7 * rows + 1.0), sharex=True, squeeze=False)
    for i, name in enumerate(joint_names):
        ax = axes[i // cols][i % cols]
        ax.axhspan(pos_min[i], pos_max[i], color=_RANGE_COLOUR, zorder=0)
        ax.axhline(pos_min[i], color="tab:red", lw=0.8)
        ax.axhline(pos_max[i], color="tab:red", lw=0.8)
        ax.plot(seconds, human_angles[:, i], "--", color="0.5", lw=0.9)
        ax.plot(seconds, angles[:, i], color="tab:blue", lw=1.3)
        if commanded_trace is not None:
            commanded_s, commanded_rad, _ = commanded_trace
            ax.plot(commanded_s, commanded_rad[:, i], color="tab:orange", lw=0.9)
        ax.set_ylabel(f"{name}\n(rad)", fontsize=9)
        ax.tick_params(labelsize=8)
        ax.grid(True, axis="x", alpha=0.3)
    for j in range(n, rows * cols):
        axes[j // cols][j % cols].axis("off")
    for ax in axes[-1]:
        ax.set_xlabel("time (s)", fontsize=9)
        ax.tick_params(labelbottom=True)
    # One legend for all panels, above them, so that it hides no trace.
    handles: list[Artist] = [
        Line2D([], [], ls="--", color="0.5", lw=0.9, label="human angle (IK, before mapping)"),
        Line2D([], [], color="tab:blue", lw=1.3, label="robot angle (retargeted)"),
    ]
    if commanded_trace is not None:
        handles.append(
            Line2D(
                [],
                [],
                color="tab:orange",
                lw=0.9,
                label=f"commanded by the safety layer ({1.0 / commanded_trace[2]:g} Hz, from rest)",
            )
        )
    handles += [
        Line2D([], [], color="tab:red", lw=0.8, label="position limit"),
        Patch(color=_RANGE_COLOUR, label="allowed range"),
    ]
    fig.legend(
        handles=handles,
        loc="upper center",
        ncol=3,
        fontsize=9,
        frameon=False,
        bbox_to_anchor=(0.5, 1.0 - 0.45 / fig.get_figheight()),
    )
    fig.suptitle(f"retargeted joint angles{': ' + title if title else ''}", fontsize=11)
    fig.tight_layout(rect=(0, 0, 1, 1.0 - 0.75 / fig.get_figheight()))
    fig.savefig(path, dpi=100)
    plt.close(fig)


_RANGE_COLOUR = "0.93"


def _commanded_trace(
    commanded: np.ndarray | None, control_period_s: float | None
) -> tuple[np.ndarray, np.ndarray, float] | None:
    """(seconds (cycles,), commanded (cycles, n) rad, period s) of the safety layer's trace, or None."""
    if commanded is None or control_period_s is None:  # JointTraces has both or neither
        return None
    return np.arange(commanded.shape[0]) * control_period_s, commanded, control_period_s
