"""Sweep figures (matplotlib, imported lazily)."""

from __future__ import annotations

import numpy as np

from fricjax.sweep.runner import SweepResult
from fricjax.sweep.statistics import influential, spearman


def plot_sweep(result: SweepResult, n_params: int = 3):
    """A figure: the ECDF of RMS per controller (left) and RMS against the ``n_params`` most
    influential parameters of the last controller (by rank correlation). Returns the figure."""
    import matplotlib.pyplot as plt

    focus = result.controllers[-1]
    top = influential(result, focus, n_params)
    fig, axes = plt.subplots(
        1, 1 + max(len(top), 1), figsize=(4.2 * (1 + max(len(top), 1)), 3.6), squeeze=False
    )
    ax = axes[0, 0]
    n = len(result.params)
    for k, name in enumerate(result.controllers):
        x = np.sort(result.metrics.rms[:, k])
        fin = np.isfinite(x)
        ax.step(
            x[fin],
            np.arange(1, fin.sum() + 1) / n,
            where="post",
            label=f"{name} (diverged {np.mean(~fin):.0%})" if (~fin).any() else name,
        )
    ax.set_xscale("log")
    ax.set_xlabel("RMS tracking error [rad]")
    ax.set_ylabel("fraction of samples")
    ax.set_title(f"ECDF over {n} joints")
    ax.legend(fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    for a, name in zip(axes[0, 1:], top):
        p = result.names.index(name)
        for k, cname in enumerate(result.controllers):
            rms = result.metrics.rms[:, k]
            ok = np.isfinite(rms)
            a.scatter(result.params[ok, p], rms[ok], s=6, alpha=0.5, label=cname)
        a.set_yscale("log")
        a.set_xlabel(name)
        a.set_ylabel("RMS [rad]")
        k = result.controllers.index(focus)
        ok = np.isfinite(result.metrics.rms[:, k])
        a.set_title(
            f"{focus}: rank corr. {spearman(result.params[ok, p], result.metrics.rms[ok, k]):+.2f}"
        )
        a.grid(True, which="both", alpha=0.3)
    if not top:
        axes[0, 1].axis("off")
    fig.tight_layout()
    return fig
