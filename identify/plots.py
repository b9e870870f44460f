"""Diagnostic plots of an identification (matplotlib, Agg): Stribeck data with the static map and
the fuzzy model's steady state, Dahl loops, measured vs predicted friction, residuals."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fricjax.friction import stribeck
from fricjax.io import save_figure_atomic


def save_plots(res, folder) -> list[Path]:
    """Write ``stribeck.png``, ``dahl.png``, ``friction.png``, ``residuals.png`` into ``folder``
    (atomically, each); returns their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder = Path(folder)
    u = res.log.info["units"]
    out = []
    p = res.params
    ss = p["steady_state"]

    fig, ax = plt.subplots(figsize=(6, 4))
    sd = res.stribeck_data
    ax.errorbar(sd.velocity, sd.friction, yerr=sd.spread, fmt="o", ms=4, label="segments")
    v = np.asarray(ss["velocity"])
    ax.plot(v, np.asarray(stribeck(res.static.stribeck, v)), label="static map")
    ax.plot(v, ss["friction"], "--", label="fuzzy steady state")
    ax.set_xscale("symlog", linthresh=float(np.min(np.abs(v[v != 0]))))
    ax.set_xlabel(f"velocity [{u['qd']}]")
    ax.set_ylabel(f"friction [{u['tau']}]")
    ax.legend()
    out.append(save_figure_atomic(fig, folder / "stribeck.png", dpi=120))
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6, 4))
    for r in res.reversals[:12]:
        sl = slice(r.start, r.stop)
        dq = res.prep.q_raw[sl] - res.prep.q_raw[r.index]
        ax.plot(dq, res.friction_measured[sl], lw=0.8)
    ax.set_xlabel(f"displacement from reversal [{u['q']}]")
    ax.set_ylabel(f"friction [{u['tau']}]")
    ax.set_title(f"Dahl data (sigma0 = {res.sigma0:.4g} {u['sigma0']})")
    out.append(save_figure_atomic(fig, folder / "dahl.png", dpi=120))
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(res.prep.t, res.friction_measured, lw=0.5, label="measured tau - J qdd - bias")
    ax.plot(res.prep.t, res.friction_model, lw=0.8, label="fuzzy model (eq. 9)")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"friction [{u['tau']}]")
    ax.legend()
    out.append(save_figure_atomic(fig, folder / "friction.png", dpi=120))
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(8, 3))
    ax.plot(res.prep.t, res.friction_measured - res.friction_model, lw=0.5)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"residual [{u['tau']}]")
    out.append(save_figure_atomic(fig, folder / "residuals.png", dpi=120))
    plt.close(fig)
    return out
