"""What ``fricjax identify`` says on success: a short summary of the fit, the drive it read
from the log, and warnings where the model is extrapolated beyond the steady data or a fit is
implausible (``fs < fc``, a level at 0). Pure functions of the params dict (lines of text)."""

from __future__ import annotations

import math

from fricjax.drivespec import units


def _units(params: dict) -> dict:

    return units(params.get("kind", "revolute"))


def summary_lines(params: dict) -> list[str]:
    """A few lines: inertia, bias, friction levels, sigma0, fit quality, nodes."""
    u = _units(params)
    s = params.get("stribeck", {})
    q = params.get("quality", {})
    r2 = (q.get("effort_dynamic") or q.get("effort_static") or {}).get("r2", math.nan)
    r2_text = f"{r2:.4f}" if not r2 < 0 else f"{r2:.3g} (below 0: worse than the mean; see warning)"
    lines = [
        f"inertia {params['inertia']:.4g} {u['inertia']}, bias {params['bias']:.4g} "
        f"{u['effort']}, effort fit r2 {r2_text}",
    ]
    if s:
        lines.append(
            f"friction: Coulomb {s['fc_pos']:.4g}/{s['fc_neg']:.4g} {u['effort']}, static "
            f"{s['fs_pos']:.4g}/{s['fs_neg']:.4g} {u['effort']} (+/-), viscous {s['fv']:.4g} "
            f"{u['damping']}, Stribeck velocity {s['vs']:.4g} {u['qd']}"
        )
    ld = params.get("load") or {}
    if ld.get("order"):
        sc = ld.get("heldout_rmse") or {}
        how = ld.get("chosen_by", "")
        lines.append(
            f"load: {ld['model']} (order {ld['order']}), first harmonic m g l "
            f"{ld['mgl']:.4g} {u['effort']} sin(q {'-' if ld['q0'] < 0 else '+'} "
            f"{abs(ld['q0']):.4g}); {how}"
            + (f"; held-out RMS {', '.join(f'{k} {v:.3g}' for k, v in sc.items())}" if sc else "")
        )
    comp = (params.get("inertia_fit") or {}).get("compliance")
    if comp:
        lines.append(
            f"compliance found from the log: J {comp['plateau_inertia']:.4g} at "
            f"{comp['plateau_hz'][0]:.3g}..{comp['plateau_hz'][1]:.3g} Hz, "
            f"{comp['drift_inertia']:.4g} at {comp['drift_hz']:.3g} Hz: the first resonance "
            f"lies above about {comp.get('resonance_above_hz', comp['cap_hz']):.3g} Hz; J "
            f"refitted with the cutoffs capped at {comp['cap_hz']:.3g} Hz (the drive model "
            "stays rigid)"
        )
    fz = params.get("fuzzy") or {}
    nodes = fz.get("nodes") or []
    lines.append(
        f"sigma0 {params.get('sigma0', math.nan):.4g} {u['stiffness']}; "
        f"{len(nodes)} fuzzy nodes"
        + (f" over {min(nodes):.3g}..{max(nodes):.3g} {u['qd']}" if nodes else "")
    )
    return lines


def warning_lines(params: dict) -> list[str]:
    """Warnings: nodes and the Stribeck curve beyond the steady segments' speeds; ``fs < fc``;
    a friction level at 0."""
    u = _units(params)
    out = []
    segs = (params.get("quality") or {}).get("segments") or []
    speeds = sorted(abs(float(g["velocity"])) for g in segs if "velocity" in g)
    nodes = [float(v) for v in (params.get("fuzzy") or {}).get("nodes") or []]
    if speeds:
        lo, hi = speeds[0], speeds[-1]
        below = [v for v in nodes if 0 < abs(v) < 0.5 * lo]
        above = [v for v in nodes if abs(v) > 1.5 * hi]
        if below:
            out.append(
                f"{len(below)} fuzzy nodes lie below the slowest steady segment ({lo:.3g} "
                f"{u['qd']}, down to {min(abs(v) for v in below):.3g} {u['qd']}): the curve "
                "there is extrapolated (Stribeck shape, not data); log slower constant-speed "
                "segments to measure it"
            )
        if above:
            out.append(
                f"{len(above)} fuzzy nodes lie above the fastest steady segment ({hi:.3g} "
                f"{u['qd']}): extrapolated"
            )
        vs = float((params.get("stribeck") or {}).get("vs", math.nan))
        if math.isfinite(vs) and vs < lo:
            out.append(
                f"Stribeck velocity {vs:.3g} {u['qd']} is below the slowest steady segment "
                f"({lo:.3g} {u['qd']}): the Stribeck dip is extrapolated"
            )
    s = params.get("stribeck") or {}
    for side in ("pos", "neg"):
        fc, fs = s.get(f"fc_{side}"), s.get(f"fs_{side}")
        if fc is None or fs is None:
            continue
        if fs < fc:
            out.append(
                f"implausible fit: static level fs_{side} {fs:.4g} < Coulomb level fc_{side} "
                f"{fc:.4g} {u['effort']}; check the log for unmodelled forces (is all of the "
                "effort in tau?)"
            )
        for name, x in ((f"fc_{side}", fc), (f"fs_{side}", fs)):
            if abs(x) < 1e-9:
                out.append(
                    f"implausible fit: {name} is 0 {u['effort']}; the log may not cover that "
                    "direction, or the fit hit its bound"
                )
    return out
