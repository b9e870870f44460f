"""The gradient tuner in the demo: the tuning-history figure and the demo row
``proposed_gradient_tuned`` from the shipped ``fricjax tune`` result (application layer, over
:mod:`fricjax.tune.tuner`)."""

from __future__ import annotations

import importlib.resources
from pathlib import Path

from fricjax import formats
from fricjax.design.synthesize import controller_from_json
from fricjax.io import save_figure_atomic
from fricjax.tune.tuner import build_problem, run_problem, tuned_to_json

#: The shipped `fricjax tune` result on the built-in joint (package data, read through
#: importlib.resources): the demo's cached row.
GRADIENT_TUNED_PATH = importlib.resources.files("fricjax") / "data" / "gradient_tuned.json"
#: Starts of the demo's tuning (``fricjax tune --method trust-region --starts 4``: Table II's gains
#: and three perturbed ones, the best kept). One start is path-dependent here: the current code's
#: single start stalls at 2.41e-4 rad where the earlier code's reached 1.02e-4 from a restored start
#: 0.1 % away in RMS; four reach 1.05e-4 (best start 3; about 3 min on 2 cores).
DEMO_TUNE_STARTS = 4


def plot_history(tuned: dict):
    """Figure of the tuning history: RMS of every accepted iterate per start, and the
    certificate every one passed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.8))
    h = tuned["history"]
    for s in sorted({e["start"] for e in h}):
        e = [x for x in h if x["start"] == s]
        ax.semilogy(
            [x["iteration"] for x in e], [x["rms"] for x in e], "o-", ms=3, label=f"start {s}"
        )
    ax.axhline(tuned["rms_initial"], color="k", ls=":", lw=0.8, label="start (Table II l_i)")
    ok = all(x["feasible"] and x["verified"] for x in h)
    cert = (tuned.get("settings") or {}).get("certificate")
    cert = cert[0] if isinstance(cert, list) and cert else cert
    if isinstance(cert, dict) and cert.get("kind") == "sampled":
        what = f"sampled-loop certificate over {len(cert.get('box') or {})} box parameters"
    else:
        g = next((x["gamma"] for x in h if x["gamma"] is not None), None)
        what = f"LMI certificate at gamma = {g}"
    ax.set(
        xlabel="iteration (accepted iterates)",
        ylabel="RMS error [rad]",
        title=f"gradient tuning, {what}: "
        f"{'every' if ok else 'NOT every'} accepted iterate certified",
    )
    ax.title.set_fontsize(9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def demo_step(ctx) -> None:
    """Demo step: the row ``proposed_gradient_tuned`` and ``tuning_history.png``.

    Uses the shipped :data:`GRADIENT_TUNED_PATH` (a `fricjax tune` result on the built-in
    joint) unless ``ctx.retune`` (then ``fricjax tune --method trust-region --starts 4`` is
    rerun, minutes: :data:`DEMO_TUNE_STARTS`).
    """
    import matplotlib.pyplot as plt

    if ctx.retune:
        prob = build_problem(ctx.joint, reference=ctx.reference, starts=DEMO_TUNE_STARTS)
        res = run_problem(prob, progress=getattr(ctx, "progress", None))
        d = tuned_to_json(res, prob)
        formats.write("tuned", Path(ctx.out) / "gradient_tuned.json", d)
    else:
        d = formats.read("tuned", GRADIENT_TUNED_PATH)
    gains = controller_from_json(d)
    _, s = ctx.run("proposed_gradient_tuned", gains)
    ctx.results["gradient_tuning"] = {
        "rms_initial": d["rms_initial"],
        "rms_final_recorded": d["rms_final"],
        "rms_resimulated": s.rms,
        "iterations": len({h["iteration"] for h in d["history"]}),
        "all_feasible_verified": all(h["feasible"] and h["verified"] for h in d["history"]),
        "n_simulations": d["n_simulations"],
        "stopped": d["stopped"],
    }
    fig = plot_history(d)
    path = save_figure_atomic(fig, Path(ctx.out) / "tuning_history.png", dpi=110)
    plt.close(fig)
    ctx.results.setdefault("figures", []).append(str(path))
