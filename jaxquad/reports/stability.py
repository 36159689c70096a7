"""Maps of sufficient conditions against what actually happens (issue 6), and their report.

For a grid of gains (lambda x alpha of one channel) or of plant parameters (mass x drag at
the Table I gains), every variant is simulated with the a-posteriori accumulators on
(:mod:`jaxquad.stability.a_posteriori`), and four certificates are computed per variant and channel:

* (3.4) **a priori** (:mod:`jaxquad.stability.a_priori`, over the :class:`~jaxquad.stability.a_priori.Box`);
* (3.4) **a posteriori** (bounds measured along that run);
* **Lyapunov** and **worst case** (:mod:`jaxquad.stability.criteria`) on the normalised loop with
  k1 = K_m lambda, k2 = K_m alpha and L = C (the a-priori C: dsigma = h + k v with
  x2 = k w + h gives dx2 = -k alpha sign(sigma) + dh when k is constant, which it is for the
  attitude channels and under the equivalent law; for z under the paper law K_m is the
  conservative choice).

Empirical outcome: *converged* = not diverged and |final error| of the channel(s) below
``tol``. The report states, for each certificate, the share of convergent variants it
certifies (its conservatism) and counts certified variants that did not converge (must be 0:
a sufficient condition that is contradicted is a bug).
"""

from __future__ import annotations

import dataclasses
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from jaxquad.physics.param_keys import with_values  # noqa: E402
from jaxquad.physics.params import Params  # noqa: E402
from jaxquad.physics.state import CHANNELS  # noqa: E402
from jaxquad.sim.batch import simulate_batch  # noqa: E402
from jaxquad.sim.settings import Settings  # noqa: E402
from jaxquad.stability.a_priori import Box, a_priori  # noqa: E402
from jaxquad.stability.criteria import lyapunov_holds, worst_case_holds  # noqa: E402

CERTIFICATES = ("a_priori", "a_posteriori", "lyapunov", "worst_case")


def study(
    overrides: dict,
    settings: Settings,
    params: Params | None = None,
    box: Box = Box(),
    q: float = 0.5,
    tol: float = 0.05,
    saturate: bool = True,
) -> pd.DataFrame:
    """Simulate the variants and attach the four certificates per channel.

    Args:
        saturate: fly every variant with Levant's saturation logic at the U_M its a-priori
            certificate uses (``gains.<ch>.u_max = U_M``), so that the simulated law is the
            one (3.4) speaks about. Without it the runs have no saturation logic.

    Returns one row per variant: the overrides, ``<ch>.converged``, ``<ch>.ISE``, and
    ``<ch>.<certificate>`` for each certificate, plus the a-priori ``<ch>.C`` and ``<ch>.K_m``.
    """
    params = Params() if params is None else params
    settings = dataclasses.replace(settings, stability=True, stability_q=q)
    if saturate:
        first = a_priori(
            with_values(params, {k: np.asarray(v, float) for k, v in overrides.items()}),
            settings.controller,
            settings.reference,
            box,
            q,
        )
        n = len(next(iter(overrides.values())))
        overrides = dict(overrides)
        for ch in CHANNELS:
            overrides[f"gains.{ch}.u_max"] = np.broadcast_to(first[ch]["U_M"], (n,)).astype(float)
    res = simulate_batch(overrides, params, settings)
    full = with_values(params, {k: np.asarray(v, float) for k, v in overrides.items()})
    post = res.stability_columns(full.gains, q)
    prior = a_priori(full, settings.controller, settings.reference, box, q)
    df = pd.DataFrame({k: np.asarray(v) for k, v in overrides.items()})
    df.columns = [c.replace(".lam", ".lambda") for c in df.columns]
    cols = res.columns()
    diverged = np.asarray(cols["diverged"], bool)
    for ch in CHANNELS:
        g = getattr(full.gains, ch)
        lam = np.broadcast_to(np.asarray(g.lam, float), diverged.shape)
        alpha = np.broadcast_to(np.asarray(g.alpha, float), diverged.shape)
        df[f"{ch}.converged"] = ~diverged & (np.abs(cols[f"{ch}.final_error"]) < tol)
        df[f"{ch}.ISE"] = cols[f"{ch}.ISE"]
        C = np.broadcast_to(prior[ch]["C"], diverged.shape)
        K_m = np.broadcast_to(prior[ch]["K_m"], diverged.shape)
        df[f"{ch}.C"] = C
        df[f"{ch}.K_m"] = K_m
        df[f"{ch}.a_priori"] = np.broadcast_to(prior[ch]["holds"], diverged.shape).astype(bool)
        df[f"{ch}.a_posteriori"] = np.asarray(post[f"{ch}.cond_holds"], bool) & ~diverged
        df[f"{ch}.lyapunov"] = lyapunov_holds(K_m * lam, K_m * alpha, C)
        df[f"{ch}.worst_case"] = worst_case_holds(K_m * lam, K_m * alpha, C)
    df["converged"] = np.logical_and.reduce([df[f"{ch}.converged"] for ch in CHANNELS])
    for cert in CERTIFICATES:
        df[cert] = np.logical_and.reduce([df[f"{ch}.{cert}"] for ch in CHANNELS])
    return df


def gain_grid(channel: str, lam, alpha, settings: Settings, **kw) -> pd.DataFrame:
    """lambda x alpha grid of one channel (other gains as in ``params``)."""
    L, A = np.meshgrid(lam, alpha, indexing="ij")
    return study(
        {f"gains.{channel}.lam": L.ravel(), f"gains.{channel}.alpha": A.ravel()}, settings, **kw
    )


def param_grid(m, k3, settings: Settings, **kw) -> pd.DataFrame:
    """plant mass x vertical drag grid at the parameters' gains (Table I by default)."""
    M, K = np.meshgrid(m, k3, indexing="ij")
    return study({"plant.m": M.ravel(), "plant.k3": K.ravel()}, settings, **kw)


def conservatism(df: pd.DataFrame, prefix: str = "") -> dict:
    """Per certificate: share of convergent variants certified, and contradictions."""
    conv = df[f"{prefix}converged"].to_numpy(bool)
    out = {}
    for cert in CERTIFICATES:
        c = df[f"{prefix}{cert}"].to_numpy(bool)
        out[cert] = {
            "certified": int(c.sum()),
            "convergent": int(conv.sum()),
            "share": float((c & conv).sum() / max(conv.sum(), 1)),
            "contradicted": int((c & ~conv).sum()),
        }
    return out


def plot_map(
    df: pd.DataFrame,
    xkey: str,
    ykey: str,
    prefix: str,
    title: str,
    path: str,
    xlabel: str,
    ylabel: str,
) -> None:
    """Empirical outcome coloured by ISE (grey: did not converge), a-priori region hatched,
    a-posteriori certified cells dotted, Lyapunov and worst-case boundaries as contours.

    Args:
        df: a :func:`study` table over the grid of columns ``xkey`` x ``ykey``.
        prefix: the channel's column prefix (``"phi."``). path: the PNG written.
    """
    xs, ys = np.sort(df[xkey].unique()), np.sort(df[ykey].unique())

    def grid(col):
        return (
            df.pivot_table(index=ykey, columns=xkey, values=col)
            .reindex(index=ys, columns=xs)
            .to_numpy(float)
        )

    ise = grid(f"{prefix}ISE")
    conv = grid(f"{prefix}converged") > 0.5
    fig, ax = plt.subplots(figsize=(7.2, 5.6))
    ax.set_facecolor("0.7")
    X, Y = np.meshgrid(np.arange(len(xs) + 1), np.arange(len(ys) + 1))
    with np.errstate(divide="ignore"):
        m = ax.pcolormesh(X, Y, np.ma.masked_where(~conv, np.log10(ise)), cmap="viridis")
    fig.colorbar(m, ax=ax, label=f"log10 {prefix}ISE (converged cells; grey: not converged)")
    _hatch(ax, grid(f"{prefix}a_priori") > 0.5)
    post = grid(f"{prefix}a_posteriori") > 0.5
    pi, pj = np.nonzero(post)
    ax.plot(pj + 0.5, pi + 0.5, "o", ms=3, color="red", label="(3.4) a posteriori holds")
    cx, cy = np.meshgrid(np.arange(len(xs)) + 0.5, np.arange(len(ys)) + 0.5)
    for cert, style in (("lyapunov", "--"), ("worst_case", "-")):
        z = grid(f"{prefix}{cert}")
        if 0 < np.nanmean(z) < 1:
            ax.contour(
                cx,
                cy,
                z,
                levels=[0.5],
                colors="orange" if cert == "lyapunov" else "cyan",
                linestyles=style,
                linewidths=1.5,
            )
    ax.legend(handles=_legend_handles(), fontsize=7, loc="upper left")
    _ticks(ax, xs, ys)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def _hatch(ax, cells: np.ndarray) -> None:
    """Hatch (white ///) every cell where ``cells`` (ny, nx) is true."""
    ny, nx = cells.shape
    for i in range(ny):
        for j in range(nx):
            if cells[i, j]:
                ax.add_patch(
                    matplotlib.patches.Rectangle(
                        (j, i), 1, 1, fill=False, hatch="///", edgecolor="white", lw=0
                    )
                )


def _legend_handles() -> list:
    """Legend entries of :func:`plot_map`'s marks (a priori, a posteriori, boundaries)."""
    return [
        matplotlib.patches.Patch(
            facecolor="none", hatch="///", edgecolor="k", label="(3.4) a priori holds"
        ),
        matplotlib.lines.Line2D(
            [], [], marker="o", ls="", color="red", ms=4, label="(3.4) a posteriori holds"
        ),
        matplotlib.lines.Line2D([], [], ls="--", color="orange", label="Lyapunov boundary"),
        matplotlib.lines.Line2D([], [], ls="-", color="cyan", label="worst-case boundary"),
    ]


def _ticks(ax, xs: np.ndarray, ys: np.ndarray) -> None:
    """At most ~8 tick labels per axis at the cell centres (xs, ys: the cells' values)."""
    step_x, step_y = max(1, len(xs) // 8), max(1, len(ys) // 8)
    ax.set_xticks(
        np.arange(len(xs))[::step_x] + 0.5, [f"{v:.3g}" for v in xs[::step_x]], fontsize=7
    )
    ax.set_yticks(
        np.arange(len(ys))[::step_y] + 0.5, [f"{v:.3g}" for v in ys[::step_y]], fontsize=7
    )


def write_report(
    out: str = "reports/stability", n: int = 16, T: float = 2.0, tol: float = 0.05, dt: float = 1e-5
) -> str:
    """Regenerate ``reports/stability/``: four gain maps and a parameter map for the paper's
    case (paper law, attitude reference, Table II, Table I gains), and README.md.

    Args:
        out: the folder. n: grid points per axis. T: horizon [s]. tol: convergence
            tolerance of |final error| (m or rad). dt: plant and controller step [s].
    """
    os.makedirs(out, exist_ok=True)
    settings = Settings(law="paper", reference="attitude", T=T, dt=dt)
    rows = _gain_maps(out, settings, n, tol)
    dfp = _param_maps(out, settings, n, tol)
    rows += [("params m x k3, channel z", "z.", dfp), ("params m x k3, channel phi", "phi.", dfp)]
    lines = _summary_lines(rows, T, dt, tol) + _sampling_lines(rows, dt)
    lines += [f"![{f}]({f})" for f in sorted(os.listdir(out)) if f.endswith(".png")]
    path = os.path.join(out, "README.md")
    with open(path, "w") as fh:
        fh.write("\n".join(lines) + "\n")
    return path


def _gain_maps(out: str, settings: Settings, n: int, tol: float) -> list[tuple]:
    """lambda x alpha study of every channel (n x n, log-spaced): CSV and map into ``out``;
    returns (label, column prefix, table) per channel."""
    units = {"z": "N", "phi": "N m", "theta": "N m", "psi": "N m"}
    ranges = {
        "z": (np.logspace(0, 3, n), np.logspace(-1, 3, n)),
        "phi": (np.logspace(-2, 2, n), np.logspace(-1, 3, n)),
        "theta": (np.logspace(-2, 2, n), np.logspace(-1, 3, n)),
        "psi": (np.logspace(-2, 2, n), np.logspace(-1, 3, n)),
    }
    rows = []
    for ch in CHANNELS:
        lam, alpha = ranges[ch]
        df = gain_grid(ch, lam, alpha, settings, tol=tol)
        df.to_csv(os.path.join(out, f"gains_{ch}.csv"), index=False)
        plot_map(
            df,
            f"gains.{ch}.lambda",
            f"gains.{ch}.alpha",
            f"{ch}.",
            f"{ch} gains, paper law: outcome vs sufficient conditions",
            os.path.join(out, f"map_gains_{ch}.png"),
            f"lambda_{ch} [{units[ch]}]",
            f"alpha_{ch} [{units[ch]}/s]",
        )
        rows.append((f"gains {ch} (lambda x alpha)", f"{ch}.", df))
    return rows


def _param_maps(out: str, settings: Settings, n: int, tol: float) -> pd.DataFrame:
    """Mass x vertical drag study at the Table I gains (n x n): CSV and the phi and z maps
    into ``out``; returns the table."""
    dfp = param_grid(np.linspace(0.3, 0.8, n), np.linspace(0.1, 1.0, n), settings, tol=tol)
    dfp.to_csv(os.path.join(out, "params_m_k3.csv"), index=False)
    for ch in ("phi", "z"):
        plot_map(
            dfp,
            "plant.m",
            "plant.k3",
            f"{ch}.",
            f"mass x drag at Table I gains: {ch} channel",
            os.path.join(out, f"map_params_{ch}.png"),
            "plant.m [kg]",
            "plant.k3 [N s/m]",
        )
    return dfp


def _summary_lines(rows: list[tuple], T: float, dt: float, tol: float) -> list[str]:
    """The README's head, the conservatism table of every study and how to read the maps."""
    lines = [
        "# Stability: sufficient conditions against what actually happens",
        "",
        "Generated by `jaxquad report stability`; do not edit by hand. The paper's case: "
        f"paper law, attitude reference, Table II vehicle, T = {T:g} s, dt = {dt:g} s, every "
        "variant flown with Levant's saturation logic at the U_M of its a-priori certificate; "
        "a channel "
        f"*converged* if the run did not diverge and its |final error| < {tol:g}. A-priori "
        f"box: {Box()} (q = 0.5; U_M = the smallest admissible where u_max = inf).",
        "",
        "Certificates: (3.4) a priori (`jaxquad/stability/a_priori.py`), (3.4) a posteriori (bounds "
        "measured along the run, `jaxquad/stability/a_posteriori.py`), and on the normalised loop with "
        "k1 = K_m lambda, k2 = K_m alpha, L = C (a priori) the Lyapunov condition and the "
        "worst-case contraction criterion (`jaxquad/stability/criteria.py`).",
        "",
        "| study | convergent | certificate | certified | share of convergent certified | certified but not convergent |",
        "|---|---|---|---|---|---|",
    ]
    for label, prefix, df in rows:
        for cert, v in conservatism(df, prefix).items():
            lines.append(
                f"| {label} | {v['convergent']} of {len(df)} | {cert} | {v['certified']} | "
                f"{v['share']:.1%} | {v['contradicted']} |"
            )
    return lines + [
        "",
        "## Reading the maps",
        "",
        "* Colour: ISE of the channel where it converged; grey: it did not.",
        "* Hatched: (3.4) holds a priori; red dots: (3.4) holds a posteriori for that run; "
        "orange dashed and cyan lines: Lyapunov and worst-case boundaries (where they cross "
        "the map).",
        "* The altitude channel shows the gap SPEC 10 describes: the loop tracks for most "
        "gains, yet (3.4) cannot hold with alpha_z below (c - k3/m) g / K_m ~ 11.8, because "
        "dh_z contains -(c - k3/m) ddz and ddz contains -g.",
        "* The last column must be 0: a sufficient condition that certifies a variant "
        "that does not converge would be a bug.",
        "",
    ]


def _sampling_lines(rows: list[tuple], dt: float) -> list[str]:
    """Why the runs use a fine step, and the certificates contradicted in this run."""
    bad = {
        cert: sum(conservatism(df, prefix)[cert]["contradicted"] for _, prefix, df in rows)
        for cert in CERTIFICATES
    }
    return [
        "## Sampling",
        "",
        "All four certificates are continuous-time statements, so the runs here use a "
        f"step of {dt:g} s. On a coarser step they are contradicted by the sampled loop, "
        "not by the theory: measured on 16 x 16 gain grids of phi and psi (T = 1-3 s), "
        "at 1 ms every certificate certified variants that chatter beyond the tolerance "
        "(lambda K_m dt reaches 20 for lambda = 100); at 1e-4 s (3.4) a priori and a "
        "posteriori were never contradicted but Lyapunov and worst case were, in 1-6 "
        "cells of small lambda and large alpha (alpha K_m dt ~ 20); at 1e-5 s none was. "
        "A certificate for the 1 kHz controller therefore needs a sampling condition "
        "beside (3.4).",
        "",
        "Certified but not convergent in this run: "
        + (
            ", ".join(f"{c} {v}" for c, v in bad.items())
            if any(bad.values())
            else "none, for every certificate"
        )
        + ".",
        "",
    ]
