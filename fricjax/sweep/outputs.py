"""Sweep outputs: CSV rows and the summary files."""

from __future__ import annotations

import csv

from fricjax.sweep.plots import plot_sweep
from fricjax.sweep.runner import STATUS_NAMES, SweepResult
from fricjax.sweep.statistics import summarize


def csv_rows(result: SweepResult) -> tuple[list[str], list[list]]:
    """Header and rows of the per-sample CSV: sample, parameter values, then per controller
    rms, max_error, peak_torque, chatter, saturated_fraction, status."""
    fields = ("rms", "max_error", "peak_torque", "chatter", "saturated_fraction", "status")
    header = ["sample", *result.names] + [f"{c}_{f}" for c in result.controllers for f in fields]
    rows = []
    m = result.metrics
    for i in range(len(result.params)):
        row = [i, *(repr(float(x)) for x in result.params[i])]
        for k in range(len(result.controllers)):
            row += [repr(float(getattr(m, f)[i, k])) for f in fields[:-1]]
            row.append(STATUS_NAMES[int(m.status[i, k])])
        rows.append(row)
    return header, rows


def write_outputs(result: SweepResult, out_dir, *, chatter_bound: float | None = None) -> dict:
    """Write ``samples.csv``, ``summary.json`` (:func:`fricjax.formats.write`, kind
    ``sweep_summary``) and ``sweep.png`` into ``out_dir`` atomically; returns the summary
    (``chatter_bound`` as in :func:`summarize`)."""
    from pathlib import Path

    from fricjax import formats
    from fricjax.io import save_figure_atomic, write_atomic

    out = Path(out_dir)
    header, rows = csv_rows(result)

    def write_csv(tmp):
        with open(tmp, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(header)
            w.writerows(rows)

    write_atomic(out / "samples.csv", write_csv)
    summary = summarize(result, chatter_bound=chatter_bound)
    summary["timing"] = result.timing
    formats.write("sweep_summary", out / "summary.json", summary)
    import matplotlib.pyplot as plt

    fig = plot_sweep(result)
    try:
        save_figure_atomic(fig, out / "sweep.png", dpi=120)
    finally:
        plt.close(fig)
    return summary
