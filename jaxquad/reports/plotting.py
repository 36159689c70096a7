"""Figures of one recorded rollout: outputs against references, tracking errors and the four
inputs, drawn up to the failure (marked with its time and reason) when the run failed."""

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


def until_failure(traj, t_fail: float | None):
    """The trajectory's samples up to the failure time (all of it when ``t_fail`` is None
    or NaN): after a failure the state is frozen, and drawn on it would look like a hover."""
    if t_fail is None or not np.isfinite(t_fail):
        return traj
    keep = np.asarray(traj.t) <= t_fail
    import jax

    return jax.tree.map(lambda a: np.asarray(a)[keep], traj)


def mark_failure(ax, failure, t_end: float | None = None) -> None:
    """A red line at the failure time; the axis runs on to ``t_end`` (the horizon) so that
    the curves are seen to stop there."""
    if failure is None:
        return
    ax.axvline(failure[0], color="red", lw=1.0, ls=":")
    if t_end is not None:
        ax.set_xlim(right=t_end)


def failure_of(row) -> tuple[float, str] | None:
    """(time, reason) of a failed table row (``diverged``, ``t_diverged``, ``reason``), else
    None: what :func:`plot_rollout` marks."""
    if not bool(row["diverged"]):
        return None
    return float(row["t_diverged"]), str(row.get("reason", "failed"))


def failure_title(title: str, failure) -> str:
    """``title`` with the failure's time and reason on a line of its own."""
    if failure is None:
        return title
    line = f"FAILED at t = {failure[0]:.4g} s: {failure[1]} (curves end there)"
    return f"{title}\n{line}" if title else line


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


def plot_error(ax, traj, channel: str) -> None:
    """One channel's tracking error r - y against time on ``ax``."""
    e = np.asarray(getattr(traj.r, channel)) - np.asarray(getattr(traj.s, channel))
    ax.plot(np.asarray(traj.t), e, lw=0.9)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"error {channel}_ref - {channel}")
    ax.grid(alpha=0.3)


def plot_path(traj, path: str, title: str = "", failure=None) -> None:
    """Position references: 3D path (reference and flown) and the per-axis errors, up to the
    failure (``failure``: (time [s], reason) or None)."""
    t_end = float(np.asarray(traj.t)[-1])
    traj = until_failure(traj, failure[0] if failure else None)
    title = failure_title(title, failure)
    t = np.asarray(traj.t)
    ref = [np.asarray(v) for v in traj.path]
    flown = [np.asarray(traj.s.x), np.asarray(traj.s.y), np.asarray(traj.s.z)]
    fig = plt.figure(figsize=(13, 5))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    if all(np.ptp(r) == 0 for r in ref):  # a held point (hold): a line would not show
        ax.plot(*[r[:1] for r in ref], "kx", ms=8, label="reference (held point)")
    else:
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
    mark_failure(ax2, failure, t_end)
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


def plot_rollout(traj, path: str, title: str = "", failure=None) -> None:
    """Save a 3x4 figure: tracking of z, phi, theta, psi (top), their errors (middle) and
    u1..u4 (bottom); for a position reference also ``<path>_path.png`` (3D path and per-axis
    errors). ``failure``: (time [s], reason) of a failed run: every curve stops there and
    the time and reason are marked."""
    if getattr(traj, "path", None) is not None:
        stem, ext = path.rsplit(".", 1) if "." in path else (path, "png")
        plot_path(traj, f"{stem}_path.{ext}", title, failure)
    t_end = float(np.asarray(traj.t)[-1])
    traj = until_failure(traj, failure[0] if failure else None)
    title = failure_title(title, failure)
    fig, axes = plt.subplots(3, 4, figsize=(16, 9))
    for i, ch in enumerate(CHANNELS):
        plot_tracking(axes[0, i], traj, ch)
        plot_error(axes[1, i], traj, ch)
        plot_input(axes[2, i], traj, ch)
        for row in axes[:, i]:
            mark_failure(row, failure, t_end)
    axes[0, 0].legend(loc="best", fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
