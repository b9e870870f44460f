"""``report.md`` and ``ecdf.png`` of ``fricjax design`` from its design.json dict
(:func:`fricjax.design_chain.run_chain`): the ranking, each controller's certificate in words
that say what it proves, the held-out ECDF and what limits the error. Both written atomically.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from fricjax.design.sampled_model import box_sides
from fricjax.io import save_figure_atomic, write_atomic

#: What each certificate proves, in words (docs/lmi.md).
CERTIFICATE_WORDS = {
    "common P": "common P: one Lyapunov matrix for every vertex, so the sampled loop is stable "
    "for every blend and switching of the nodes and every plant in the box's corner hull "
    "(not quantization, not saturation)",
    "frozen-vertex stability": "frozen-vertex stability: each frozen node x box corner of the "
    "sampled loop is stable (spectral radius < 1); not the blend or switching of the nodes",
    None: "no certificate",
}
#: What each switch of the limits stage removes.
SWITCH_WORDS = {
    "friction": "friction (the plant's, with the controller's friction feed-forward)",
    "chatter": "chatter sources (effort noise and encoder quantization)",
    "filter": "velocity filter",
}


def write_ecdf(d: dict, path) -> Path | None:
    """The empirical CDF of every controller's held-out RMS (log axis) as a PNG at ``path``
    (matplotlib's Agg backend); None without a sweep."""
    rms = (d.get("heldout") or {}).get("rms")
    if not rms:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    unit = "m" if d.get("kind_of_joint") == "prismatic" else "rad"
    fig, ax = plt.subplots(figsize=(6, 4))
    for name in d.get("ranking", rms):
        x = np.sort(np.asarray(rms[name], float))
        x = x[np.isfinite(x)]
        if x.size:
            ax.step(x, np.arange(1, x.size + 1) / len(rms[name]), where="post", label=name)
    ax.set_xscale("log")
    ax.set_xlabel(f"held-out RMS tracking error [{unit}]")
    ax.set_ylabel("fraction of held-out joints")
    ax.set_title(f"{d['heldout']['n_samples']} held-out joints, seed {d['heldout']['seed']}")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    try:
        return save_figure_atomic(fig, path, dpi=110)
    finally:
        plt.close(fig)


def _g(x, fmt=".3g") -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    return format(x, fmt)


def _pct(x) -> str:
    return "-" if x is None else f"{100 * x:.2g} %"


def _ranking_table(d: dict, u: str) -> list:
    lines = [
        f"| rank | controller | held-out median [{u}] | p95 [{u}] | chatter margin "
        "(bound / p95) | over the bound | saturated runs (periods, median) | certificate | "
        "largest vertex radius | file |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for i, k in enumerate(d.get("ranking", []), 1):
        e = d["kinds"][k]
        h, c = e["heldout"], e.get("certificate") or {}
        lines.append(
            f"| {i} | {k} | {_g(h['rms_median'])} | {_g(h['rms_p95'])} | "
            f"{_g(h['chatter_margin'])} | {h['chatter_over_bound']:.1%} | "
            f"{h['saturated_fraction']:.1%} ({_pct(h.get('saturated_periods_median'))}) | "
            f"{c.get('kind') or 'none'} | "
            f"{_g(c.get('largest_vertex_radius'), '.6f')} | {e.get('certified')} |"
        )
    return lines


def _others(d: dict) -> list:
    lines = []
    for k, e in d["kinds"].items():
        if k in d.get("ranking", []):
            continue
        why = e.get("reason") or e["status"]
        near = e.get("nearest_feasible") or {}
        hint = ""
        if near:
            hint = (
                f"; nearest feasible request: chatter bound {_g(near.get('chatter_bound'))}, "
                f"box width {_g(near.get('box_width'))}"
            )
        lines.append(f"* **{k}**: not ranked ({e['status']}: {why}{hint})")
    return lines


def _limits(d: dict, u: str) -> list:
    lim = d.get("limits")
    if not lim:
        return ["No controller was tuned and certified: nothing to re-simulate."]
    lines = [
        f"The best controller ({lim['controller']}) re-simulated on the nominal joint over "
        f"the same reference, RMS {_g(lim['rms'])} {u}, with one thing switched off at a time:",
        "",
        f"| switched off | RMS [{u}] | ratio to as-is |",
        "| --- | --- | --- |",
    ]
    for name, s in lim["switched_off"].items():
        lines.append(f"| {SWITCH_WORDS.get(name, name)} | {_g(s['rms'])} | {_g(s['ratio'])} |")
    if lim["limit"] is not None:
        best = lim["switched_off"][lim["limit"]]
        verdict = (
            f"The largest drop comes with the {SWITCH_WORDS[lim['limit']]} switched off (ratio "
            f"{_g(best['ratio'])}): that is what limits the error on this joint."
        )
    else:
        verdict = (
            "No switch lowers the error by 5 % or more: none of the three alone limits it on "
            "this reference (a ratio above 1: the tuned gains rely on that part)."
        )
    return lines + ["", verdict]


def _width_words(w) -> str:
    """``+-20 %`` of a box entry, ``-47 % / +139 %`` of an asymmetric one."""
    d, u = box_sides(w)
    return f"+-{100 * d:.3g} %" if d == u else f"-{100 * d:.3g} % / +{100 * u:.3g} %"


def render(d: dict) -> str:
    """The text of report.md."""
    u = "m" if d.get("kind_of_joint") == "prismatic" else "rad"
    eu = "N" if u == "m" else "N m"
    r = d["rules"]
    box = ", ".join(f"{k} {_width_words(v)}" for k, v in r["box"].items()) or "none"
    out = [
        f"# fricjax design: {d['joint']}",
        "",
        f"Rules, the same for every controller: chatter bound {_g(r['chatter_bound'])} {eu} "
        f"(the drive's), reference {r['reference']} ({_g(r.get('reference_duration'))} s), "
        f"uncertainty box {box}; {d['settings']['plants']} training plants, "
        f"{_g(d['settings']['seconds_per_kind'], '.0f')} s of synthesis and tuning per "
        f"controller ({d['settings']['method']}).",
        "",
        "## Ranking (held-out joints)",
        "",
    ]
    if d.get("ranking"):
        h = d["heldout"]
        out += _ranking_table(d, u)
        out += ["", f"{h['n_samples']} held-out joints drawn at seed {h['seed']} (the training "
                "plants at seed 0). ![held-out RMS ECDF](ecdf.png)"]  # fmt: skip
        p = d.get("p_best_beats_dob")
        if p is not None:
            lo, hi = d["p_best_beats_dob_ci95"]
            out += ["", f"P({d['ranking'][0]} beats dob) = {p:.3f} (Wilson 95 % CI "
                    f"{lo:.3f}..{hi:.3f})."]  # fmt: skip
    else:
        out.append("No controller was tuned and certified yet.")
    out += _others(d)
    out += ["", "## Certificates", ""]
    for k, e in d["kinds"].items():
        c = e.get("certificate") or (e.get("synthesis") or {}).get("certificate") or {}
        if c:
            left = f"; nodes left out: {c['excluded_nodes']}" if c.get("excluded_nodes") else ""
            out.append(
                f"* **{k}**: {CERTIFICATE_WORDS[c.get('kind')]}; {c['n_vertices']} vertices "
                f"({len(c.get('nodes', []))} nodes x the box corners){left}."
            )
    out += ["", "## What limits the error on this joint", ""] + _limits(d, u)
    return "\n".join(out) + "\n"


def write_report(d: dict, out_dir) -> Path:
    """Write ``report.md`` (and ``ecdf.png``) into ``out_dir``; returns report.md's path."""
    out = Path(out_dir)
    write_ecdf(d, out / "ecdf.png")
    text = render(d)

    def write(tmp):
        with open(tmp, "w") as f:
            f.write(text)

    return write_atomic(out / "report.md", write)
