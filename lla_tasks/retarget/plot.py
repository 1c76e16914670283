"""A figure to check a retarget by eye: robot beside the human at one frame, and foot heights.

Panels: (1) side view (x–z) and (2) front view (y–z) of the human skeleton (grey, scaled to the
robot's size about its hip midpoint so the two are comparable, shifted sideways) beside the
robot's key bodies and their targets (blue dots, red crosses), both in the clip's world frame;
(3) the lowest sole point of each robot foot over time with the human stance shaded and the
chosen frame marked. Saved as PNG; uses the non-interactive Agg backend.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lla_tasks.motion.skeleton import PARENTS
from lla_tasks.retarget.quality import foot_track
from lla_tasks.retarget.retarget import RetargetResult, RobotContext
from lla_tasks.robots.geometry import body_poses

__all__ = ["plot_retarget_frame"]


def _robot_edges(ctx: RobotContext) -> list[tuple[int, int]]:
    """Pairs of key-body indices to draw as bones (parent chain in the model tree)."""
    model, keys = ctx.model, list(ctx.spec.key_bodies)
    ids = [model.body(b).id for b in keys]
    edges = []
    for i, bid in enumerate(ids):
        parent = model.body_parentid[bid]
        while parent > 0 and parent not in ids:
            parent = model.body_parentid[parent]
        if parent > 0:
            edges.append((ids.index(parent), i))
    return edges


def _draw_views(axes, human: np.ndarray, kpos: np.ndarray, ktgt: np.ndarray, edges) -> None:
    """Side (x–z) and front (y–z) views: human shifted 0.6 m back / right, robot, targets."""
    views = [(0, 2, "side (x–z)"), (1, 2, "front (y–z)")]
    for ax, (a, b, name) in zip(axes, views, strict=True):
        off = -0.6  # along the horizontal axis of the view
        for c, p in enumerate(PARENTS):
            if p >= 0:
                ax.plot(
                    [human[p, a] + off, human[c, a] + off],
                    [human[p, b], human[c, b]],
                    color="0.5",
                    lw=2,
                )
        for i, k in edges:
            ax.plot([kpos[i, a], kpos[k, a]], [kpos[i, b], kpos[k, b]], color="tab:blue", lw=2)
        ax.scatter(kpos[:, a], kpos[:, b], s=18, color="tab:blue", label="robot key bodies")
        ax.scatter(ktgt[:, a], ktgt[:, b], marker="x", s=30, color="tab:red", label="IK targets")
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_aspect("equal")
        ax.set_title(f"{name}; human (grey, robot-scaled) shifted −0.6 m")
        ax.legend(loc="upper right", fontsize=7)


def _draw_feet(ax, lowest: np.ndarray, stance: np.ndarray, fps: float, frame: int) -> None:
    """Lowest sole point of each foot over time (cm) with the human stance shaded below 0."""
    t = np.arange(len(lowest)) / fps
    for k, (side, color) in enumerate([("left", "tab:green"), ("right", "tab:purple")]):
        ax.plot(t, lowest[:, k] * 100, color=color, label=f"{side} sole lowest point")
        ax.fill_between(
            t,
            -1 - k,
            -k,
            where=stance[:, k],
            color=color,
            alpha=0.3,
            step="mid",
            label=f"{side} human stance",
        )
    ax.axvline(frame / fps, color="k", ls="--", lw=0.8)
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("height (cm)")
    ax.legend(fontsize=7)
    ax.set_title("robot foot heights (IK rate)")


def plot_retarget_frame(
    result: RetargetResult,
    ctx: RobotContext,
    joints: np.ndarray,
    fps: float,
    frame: int,
    path: str | Path,
    title: str = "",
) -> Path:
    """Draw frame ``frame`` (index at the input rate) of a retarget and save a PNG.

    Args:
        result: The retarget result.
        ctx: Its robot context.
        joints: ``(T, 22, 3)`` the human clip it came from (m, Z-up), at ``fps``.
        fps: Input frame rate.
        frame: Input-rate frame to draw.
        path: Output PNG path.
        title: Figure title.

    Returns:
        The written path.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    spec, model = ctx.spec, ctx.model
    kpos = body_poses(
        model, result.qpos_ik[frame : frame + 1], [model.body(b).id for b in spec.key_bodies]
    )[0][0]  # (K, 3)
    ktgt = result.targets.pos[frame, spec.key_body_rows()]
    hip_c = 0.5 * (joints[frame, 1] + joints[frame, 2])
    scale = float(result.info.get("root_scale", 1.0))
    human = (joints[frame] - hip_c) * scale  # robot-sized, about the hip midpoint
    human[:, :2] += kpos[0, :2]
    human[:, 2] += hip_c[2] * scale
    fig, axes = plt.subplots(1, 3, figsize=(15, 5), gridspec_kw={"width_ratios": [1, 1, 1.6]})
    _draw_views(axes[:2], human, kpos, ktgt, _robot_edges(ctx))
    feet = foot_track(model, spec, result.qpos_ik, ctx.skeleton.foot)
    _draw_feet(axes[2], feet.lowest, result.targets.stance, fps, frame)
    fig.suptitle(title or f"{spec.name}, frame {frame}")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
