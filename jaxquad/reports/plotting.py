"""Figures of one recorded rollout: outputs against references, and the four inputs."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from jaxquad.physics.state import CHANNELS  # noqa: E402

LABELS = {
    "z": "altitude z [m]",
    "phi": "phi (about x) [rad]",
    "theta": "theta (about y) [rad]",
    "psi": "psi (about z) [rad]",
}
INPUT_LABELS = {
    "z": "u1 thrust [N]",
    "phi": "u2 torque x [N m]",
    "theta": "u3 torque y [N m]",
    "psi": "u4 torque z [N m]",
}


def plot_tracking(ax, traj, channel: str, label: str | None = None, ref: bool = True):
    """Draw one channel's output (and reference) against time on ``ax``."""
    t = np.asarray(traj.t)
    if ref:
        ax.plot(t, np.asarray(getattr(traj.r, channel)), "k--", lw=1.0, label="reference")
    ax.plot(t, np.asarray(getattr(traj.s, channel)), lw=1.2, label=label or "output")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(LABELS[channel])
    ax.grid(alpha=0.3)


def plot_input(ax, traj, channel: str, label: str | None = None):
    """Draw one channel's input (what the plant received) against time on ``ax``."""
    ax.plot(np.asarray(traj.t), np.asarray(getattr(traj.u, channel)), lw=0.8, label=label)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(INPUT_LABELS[channel])
    ax.grid(alpha=0.3)


def plot_path(traj, path: str, title: str = "") -> None:
    """Position references: 3D path (reference and flown) and the per-axis errors."""
    t = np.asarray(traj.t)
    ref = [np.asarray(v) for v in traj.path]
    flown = [np.asarray(traj.s.x), np.asarray(traj.s.y), np.asarray(traj.s.z)]
    fig = plt.figure(figsize=(13, 5))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    ax.plot(*ref, "k--", lw=1.0, label="reference")
    ax.plot(*flown, lw=1.2, label="flown")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.legend(fontsize=8)
    ax2 = fig.add_subplot(1, 2, 2)
    for name, r, f in zip("xyz", ref, flown):
        ax2.plot(t, r - f, lw=1.0, label=f"e_{name} = {name}_ref - {name}")
    ax2.set_xlabel("t [s]")
    ax2.set_ylabel("position error [m]")
    ax2.grid(alpha=0.3)
    ax2.legend(fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def record_every_for(n_ctrl: int, target: int = 100_000) -> int:
    """Smallest divisor of n_ctrl that keeps at most ~target samples for a plot.

    Decimating a signal that chatters at the sampling rate aliases it (every k-th sample of a
    period-2 oscillation is one side of it), so plots keep every sample up to ``target``.
    """
    for k in range(max(1, n_ctrl // target), n_ctrl + 1):
        if n_ctrl % k == 0:
            return k
    return n_ctrl


def plot_rollout(traj, path: str, title: str = "") -> None:
    """Save a 2x4 figure: tracking of z, phi, theta, psi (top) and u1..u4 (bottom); for a
    position reference also ``<path>_path.png`` (3D path and per-axis errors)."""
    if getattr(traj, "path", None) is not None:
        stem, ext = path.rsplit(".", 1) if "." in path else (path, "png")
        plot_path(traj, f"{stem}_path.{ext}", title)
    fig, axes = plt.subplots(2, 4, figsize=(16, 6.5))
    for i, ch in enumerate(CHANNELS):
        plot_tracking(axes[0, i], traj, ch)
        plot_input(axes[1, i], traj, ch)
    axes[0, 0].legend(loc="best", fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
