"""Sweep outputs: CSV rows and the summary files."""

from __future__ import annotations

import csv
from pathlib import Path

from fricjax import formats
from fricjax.io import write_all_atomic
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


def write_outputs(
    result: SweepResult, out_dir, *, chatter_bound: float | None = None, amend=None
) -> dict:
    """Write ``samples.csv``, ``summary.json`` (:func:`fricjax.formats.write`, kind
    ``sweep_summary``) and ``sweep.png`` into ``out_dir``, all or none
    (:func:`fricjax.io.write_all_atomic`); returns the summary (``chatter_bound`` as in
    :func:`summarize`; ``amend(summary)``, if given, adds to it before it is written)."""

    import matplotlib.pyplot as plt

    out = Path(out_dir)
    header, rows = csv_rows(result)

    def write_csv(tmp):
        with open(tmp, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(header)
            w.writerows(rows)

    summary = summarize(result, chatter_bound=chatter_bound)
    summary["timing"] = result.timing
    if amend is not None:
        amend(summary)
    fig = plot_sweep(result)
    try:
        write_all_atomic(
            [
                (out / "samples.csv", write_csv),
                (out / "summary.json", lambda tmp: formats.write("sweep_summary", tmp, summary)),
                (out / "sweep.png", lambda tmp: fig.savefig(tmp, format="png", dpi=120)),
            ]
        )
    finally:
        plt.close(fig)
    return summary
