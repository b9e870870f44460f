"""The whole identification: log -> prepared signals -> static fit -> sigma0 -> fuzzy fit ->
uncertainty box -> params dict (``"format": "fricjax.params/1"``).

Over 500 lines: the identification's one sequence of steps and the params dict it writes; each
step's method lives in its own module (static, dynamic, inertia, prepare).
"""

from __future__ import annotations

import sys
from typing import NamedTuple

import numpy as np

from fricjax.errors import DataError, ParameterError, message

from ._blas import single_threaded
from .assemble import Assembly, assemble, uncertainty_box
from .dynamic import (
    DynamicFit,
    auto_nodes,
    effective_samples,
    fit_fuzzy,
    fit_sigma0,
    refine_nodes,
    simulate_fuzzy_np,
)
from .inertia import InertiaFit, fit_inertia
from .log import Log, check_effort, load_log
from .prepare import (
    Prepared,
    Segment,
    StribeckData,
    _velocity_noise,
    find_constant_velocity,
    find_reversals,
    prepare,
    segment_stats,
)
from .static import Rows, StaticFit, fit_static


class Identification(NamedTuple):
    """Everything :func:`identify` found; ``params`` is the JSON-ready dict."""

    log: Log
    prep: Prepared
    segments: list
    reversals: list
    static: StaticFit
    stribeck_data: StribeckData
    sigma0: float
    sigma0_curve: list
    dynamic: DynamicFit
    friction_measured: np.ndarray  # (n,) tau - J qdd - bias (filtered)
    friction_model: np.ndarray  # (n,) eq. 9 driven by the log's velocity
    params: dict
    inertia_fit: InertiaFit | None = None


def _rows(prep: Prepared, segments, reversals, v_min):
    mask = np.abs(prep.qd) > v_min
    edge = int(np.ceil(1.5 / (prep.cutoff * prep.dt)))  # filtfilt edge transients
    mask[:edge] = False
    mask[len(mask) - edge :] = False
    for s in segments:
        mask[s.start : s.stop] = False
    for r in reversals:
        mask[r.start : r.stop] = False
    k = max(1, int(np.floor(1.0 / prep.dt / (5 * prep.cutoff))))
    idx = np.flatnonzero(mask)[::k]
    parts = [(prep.qdd[idx], prep.qd[idx], prep.tau[idx], np.full(len(idx), float(k)))]
    for s in segments:
        sl = slice(s.start, s.stop)
        parts.append(
            (
                [prep.qdd[sl].mean()],
                [s.velocity],
                [prep.tau_raw[sl].mean()],
                [float(s.stop - s.start)],
            )
        )
    return Rows(*(np.concatenate([np.asarray(p[i], float) for p in parts]) for i in range(4)))


@single_threaded
def identify(
    log,
    *,
    cutoff: float | None = None,
    resonance: float | None = None,
    bias: float | None = None,
    segments=None,
    nodes=None,
    nodes_per_decade: int = 4,
    sigma0: float | None = None,
    method: str = "lm",
    steady_weight: float = 1.0,
    steady_constraint: str = "hard",
    node_tol: float = 0.005,
    maxiter: int = 40,
    inertia: str | float = "cv",
    steady_source: str = "map",
    load=None,
    progress: bool = False,
    **load_kwargs,
) -> Identification:
    """Identify inertia, bias, static Stribeck map, ``sigma0`` and the fuzzy model from a log.

    ``log``: a :class:`Log` or anything :func:`load_log` reads (``load_kwargs`` go to it).
    ``cutoff`` [Hz]: filter cutoff (default :func:`auto_cutoff`, capped at ``resonance/4`` when
    the joint's first resonance ``resonance`` [Hz] is given). ``bias``: None to fit it, or known.
    ``segments``: explicit constant-velocity segments as ``(t0, t1)`` pairs [s] (default:
    detected). ``nodes``: fuzzy node velocities (default :func:`auto_nodes` over the log's speed
    range). ``sigma0``: fixed presliding stiffness (default: fitted on the reversals).
    ``method``: ``"lm"`` or ``"lbfgs"`` for the dynamic fit. ``steady_weight``: weight of the
    Stribeck data (segment means, per sample) in the dynamic fit, 0 for the transients alone.
    ``steady_constraint``: ``"hard"`` (default) ties the fuzzy model's steady state to the
    static map at every node (only ``d0`` is fitted to the transients), ``"weighted"`` frees
    the node levels (the Stribeck data then enter with ``steady_weight``). ``node_tol``: with
    the default nodes, nodes are added until the fuzzy steady state interpolates the static
    map within this relative error (:func:`refine_nodes`).
    ``inertia``: ``"cv"`` (default) takes ``J`` from :func:`fit_inertia` (robust inverse
    dynamics over the whole log, cutoff and model chosen by cross-validation, never worse on
    its held-out criterion than the IDIM-LS it also computes) and holds it in the static fit;
    ``"joint"`` fits ``J`` together with the static map on the rows below (the 0.1 behaviour);
    a number holds a known ``J``. ``steady_source``: ``"map"`` (default) anchors the fuzzy
    model's steady state on the static Stribeck map; ``"segments"`` puts the nodes at the
    constant-velocity segments' speeds and anchors the steady state on their mean friction
    (a data-driven curve, for friction the Stribeck family does not fit, e.g. a joint that
    creeps below its friction level); with ``nodes`` given it is ignored.
    ``load``: the position-dependent load (:func:`fricjax.identify.inertia.parse_load`):
    None/``"auto"`` (default: none, gravity or a Fourier series of order 2..3 in ``q``, chosen
    by :func:`fit_inertia`'s held-out criterion, revolute joints only), ``"none"``,
    ``"gravity"`` (``m g l sin(q + q0)``) or ``"fourier:N"``; identified with ``J``, bias and
    friction, then subtracted from the effort before the friction fits (``params["load"]``).
    With ``inertia`` ``"joint"`` or a number, a load is fitted only when forced.
    ``progress``: tqdm bar on stderr.

    Steps: :func:`_inertia_and_prepare` (J, load, filter), :func:`_static_step` (segments,
    reversals, the static map), :func:`_dynamic_step` (nodes, sigma0, the fuzzy fit), then
    :func:`assemble` and :func:`_finish` (the params dict).
    """
    if not isinstance(log, Log):
        log = load_log(log, **load_kwargs)
    check_effort(log)
    from .inertia import parse_load

    order = parse_load(load)
    _check_options(inertia, steady_constraint, steady_source)
    ifit, prep, load_block, tau_load = _inertia_and_prepare(log, cutoff, resonance, inertia, order)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=None, desc="identify", unit="it", file=sys.stderr, leave=False)
    try:
        st_step = _static_step(log, prep, segments, bias, inertia, ifit, bar)
        dyn_step = _dynamic_step(
            prep,
            st_step,
            nodes=nodes,
            nodes_per_decade=nodes_per_decade,
            node_tol=node_tol,
            sigma0=sigma0,
            method=method,
            steady_weight=steady_weight,
            steady_constraint=steady_constraint,
            steady_source=steady_source,
            maxiter=maxiter,
            bar=bar,
        )
    finally:  # closed before any error message, so that stays one line
        if bar is not None:
            bar.close()
    dyn = dyn_step.dyn
    f_model = simulate_fuzzy_np(dyn.fuzzy, prep.qd, prep.dt, _z0(dyn, st_step.f_meas, prep))
    parts = Assembly(
        log,
        prep,
        st_step.segs,
        st_step.revs,
        st_step.static,
        st_step.sdata,
        dyn_step.s0,
        dyn_step.s0_rmse,
        dyn,
        st_step.f_meas,
        f_model,
        dyn_step.v_lo,
        dyn_step.v_hi,
        dyn_step.windows,
        method,
        uncertainty_box(
            dyn_step.s0, dyn_step.curve, dyn_step.n_eff_rev, float(dyn.fuzzy.d0), dyn.d0_halfwidth
        ),
        tau_load,
    )
    params = _finish(assemble(parts), parts, st_step, ifit, load_block)
    return Identification(
        *(log, prep, parts.segs, parts.revs, parts.static, parts.sdata, parts.s0),
        *(dyn_step.curve, dyn, parts.f_meas, f_model, params, ifit),
    )


def _check_options(inertia, steady_constraint, steady_source):
    """Refuse an unknown ``inertia``, ``steady_constraint`` or ``steady_source`` before any
    fit (one line naming the option, :class:`fricjax.errors.ParameterError`)."""

    if isinstance(inertia, str) and inertia not in ("cv", "joint"):
        raise ParameterError(
            message("inertia", "'cv', 'joint' or a number", inertia, "pass one of them")
        )
    if steady_constraint not in ("hard", "weighted"):
        raise ParameterError(
            message("steady_constraint", "'hard' or 'weighted'", steady_constraint, "pass one")
        )
    if steady_source not in ("map", "segments"):
        raise ParameterError(
            message("steady_source", "'map' or 'segments'", steady_source, "pass one")
        )


def _inertia_and_prepare(log, cutoff, resonance, inertia, order):
    """The inertia fit (:func:`fit_inertia`, with ``inertia="cv"`` or a load asked for), the
    filter cutoff (given, or :func:`auto_cutoff` capped at a quarter of the resonance, the
    compliance found and the inertia fit's validation cutoff), the prepared signals with the
    identified load off the effort. Returns ``(ifit, prep, load_block, tau_load (n,))``."""
    from .inertia import load_torque
    from .prepare import auto_cutoff

    ifit = None
    if inertia == "cv" or order:
        ifit = fit_inertia(log, max_cutoff=resonance / 4.0 if resonance else cutoff, load=order)
    fc = cutoff
    if fc is None:
        fc = auto_cutoff(log.q, log.dt)
        if resonance:
            fc = min(fc, resonance / 4.0)
        elif ifit is not None and ifit.compliance:
            fc = min(fc, ifit.compliance["cap_hz"])
        if ifit is not None:
            # no higher than where the acceleration is clean (the inertia fit's validation
            # cutoff: errors-in-variables correction <= 2%); above it J qdd is mostly noise
            fc = min(fc, ifit.validation_cutoff)
    prep = prepare(log, cutoff=fc)
    load_block = ifit.load if ifit is not None else None
    tau_load = load_torque(load_block, prep.q)
    if load_block and load_block["order"]:
        # the identified load off the effort: the friction fits see tau - load(q)
        prep = prep._replace(tau=prep.tau - tau_load, tau_raw=prep.tau_raw - tau_load)
    return ifit, prep, load_block, tau_load


class _StaticStep(NamedTuple):
    """What :func:`_static_step` found: segments, reversals, the velocity threshold, the
    static fit (and how its class was chosen), the Stribeck data, the measured friction
    ``tau_raw - J qdd - bias`` ``(n,)``, the held ``J`` (None: fitted) and the hunting flags."""

    segs: list
    revs: list
    v_min: float
    static: StaticFit
    static_choice: dict
    sdata: StribeckData
    f_meas: np.ndarray
    J_fixed: float | None
    hunting: np.ndarray


def _explicit_segments(prep, segments):
    """``[(t0, t1), ...]`` [s] -> :class:`Segment` list (chord velocity of the raw position)."""
    segs = []
    for a, b in segments:
        i0, i1 = np.searchsorted(prep.t, [a, b])
        if i1 - i0 < 3:
            raise DataError(
                f"segments: ({a}, {b}) s holds fewer than 3 samples; pass "
                "segments inside the log's time range"
            )
        vel = (prep.q_raw[i1 - 1] - prep.q_raw[i0]) / (prep.t[i1 - 1] - prep.t[i0])
        segs.append(Segment(int(i0), int(i1), float(vel)))
    return segs


def _static_step(log, prep, segments, bias, inertia, ifit, bar) -> _StaticStep:
    """Segments (detected or given), reversals, the regression rows and the static map
    (:func:`fit_static`, ``J`` held at the inertia fit's or the given value, then
    :func:`_simplest_static`), the Stribeck data and the measured friction."""
    segs = find_constant_velocity(prep) if segments is None else _explicit_segments(prep, segments)
    revs = find_reversals(prep)
    v_min = 10 * _velocity_noise(prep)
    rows = _rows(prep, segs, revs, v_min)
    if inertia == "cv":
        J_fixed = ifit.inertia
    elif inertia == "joint":
        J_fixed = None
    else:
        J_fixed = float(inertia)
    _, hunting = _hunting(log, prep, segs, len(rows.v) - len(segs))
    held = None
    if J_fixed is None:
        static = fit_static(rows, bias=bias, robust=True, progress=bar)
    else:
        held = Rows(np.zeros_like(rows.qdd), rows.v, rows.tau - J_fixed * rows.qdd, rows.w)
        st0 = fit_static(held, bias=bias, robust=True, progress=bar)
        static = st0._replace(inertia=float(J_fixed), rows=rows)
    srows = rows if J_fixed is None else held
    static, static_choice = _simplest_static(static, srows, bias, J_fixed)
    J, b = static.inertia, static.bias
    sdata = segment_stats(prep, segs, J, b)
    # raw effort: the filter would smear the presliding transients the dynamic model must fit
    f_meas = prep.tau_raw - J * prep.qdd - b
    return _StaticStep(segs, revs, v_min, static, static_choice, sdata, f_meas, J_fixed, hunting)


class _DynamicStep(NamedTuple):
    """What :func:`_dynamic_step` found: the node range, sigma0 (its RMS on the reversals,
    error curve and effective sample count), the reversal windows and the fuzzy fit."""

    v_lo: float
    v_hi: float
    s0: float
    s0_rmse: float
    curve: list
    n_eff_rev: float
    windows: list
    dyn: DynamicFit


def _node_range(prep, sdata, v_min):
    """``(v_lo, v_hi)``: the slowest steady speed or the 1st percentile of the moving speeds,
    whichever is lower (but above the velocity noise), up to the fastest speed in the log."""
    moving = np.abs(prep.qd) > v_min
    speeds = np.abs(prep.qd[moving])
    v_lo = float(max(np.percentile(speeds, 1), 3 * v_min))
    if len(sdata.velocity):
        v_lo = min(v_lo, float(np.min(np.abs(sdata.velocity))))
    v_hi = float(np.percentile(speeds, 99.9))
    return min(v_lo, v_hi / 10), v_hi


def _segment_nodes(sdata):
    """Nodes at the hold speeds (one per speed, 2 significant digits) and the magnitude of
    the holds' mean friction there (1 at the zero node, unused): ``(nodes, anchor)``."""
    sv = np.round(np.asarray(sdata.velocity), 12)
    uniq = {}
    for vk, fk, nk in zip(sv, sdata.friction, sdata.n):
        key = float(np.sign(vk) * float(f"{abs(vk):.2g}"))  # one node per hold speed
        a = uniq.setdefault(key, [0.0, 0.0, 0.0])
        a[0] += vk * nk
        a[1] += fk * nk
        a[2] += nk
    pts = sorted((a[0] / a[2], a[1] / a[2]) for a in uniq.values())
    nodes = np.array([p[0] for p in pts if p[0] < 0] + [0.0] + [p[0] for p in pts if p[0] > 0])
    fr = {p[0]: p[1] for p in pts}
    return nodes, np.array([abs(fr[x]) if x != 0 else 1.0 for x in nodes])


def _dynamic_step(
    prep,
    ss: _StaticStep,
    *,
    nodes,
    nodes_per_decade,
    node_tol,
    sigma0,
    method,
    steady_weight,
    steady_constraint,
    steady_source,
    maxiter,
    bar,
) -> _DynamicStep:
    """The fuzzy nodes (given, at the holds, or :func:`auto_nodes` refined on the static map),
    ``sigma0`` on the reversals (:func:`fit_sigma0`, unless given) and the fuzzy model fitted
    through its simulation (:func:`fit_fuzzy`)."""
    st, sdata = ss.static.stribeck, ss.sdata
    v_lo, v_hi = _node_range(prep, sdata, ss.v_min)

    def _static_mag(vv):
        vv = np.asarray(vv, float)
        return np.abs(np.sign(vv) * _np_level(st, vv) + st.fv * vv)

    seg_anchor = None
    if nodes is None and steady_source == "segments" and len(sdata.velocity) >= 2:
        nodes, seg_anchor = _segment_nodes(sdata)
    if nodes is None:
        nodes = auto_nodes(v_lo, v_hi, nodes_per_decade)
        if node_tol:
            nodes = refine_nodes(nodes, _static_mag, _steady_on_map(st), tol=node_tol)
    nodes = np.asarray(nodes, float)
    levels0 = _np_level(st, nodes)
    if seg_anchor is not None:  # eq. 8 start on the segments' friction
        lv = np.maximum(seg_anchor - st.fv * np.abs(nodes), 1e-3 * seg_anchor)
        levels0 = np.where(nodes != 0, lv, 1.0)
    windows = [(r.start, r.stop) for r in ss.revs]
    if sigma0 is None:
        if not windows:
            raise DataError(
                "log: no velocity reversal found to fit sigma0 (presliding "
                "stiffness); log a motion that reverses, or pass --sigma0"
            )
        s0, s0_rmse, curve, rev_res = fit_sigma0(
            nodes, levels0, st.fv, prep.qd, prep.dt, ss.f_meas, windows, return_residual=True
        )
        n_eff_rev = effective_samples(rev_res)
    else:
        s0, s0_rmse, curve, n_eff_rev = float(sigma0), float("nan"), [], float("nan")
    steady = None
    if len(sdata.velocity):
        steady = (sdata.velocity, sdata.friction, sdata.n * steady_weight)
    anchor = _static_mag(nodes) if steady_constraint == "hard" else None
    if seg_anchor is not None:
        anchor = seg_anchor
    dyn = fit_fuzzy(
        nodes,
        levels0,
        st.fv,
        s0,
        prep.qd,
        prep.dt,
        ss.f_meas,
        method=method,
        steady=steady,
        anchor=anchor,
        fit_d0=anchor is None,
        maxiter=maxiter,
        progress=bar,
    )
    return _DynamicStep(v_lo, v_hi, s0, s0_rmse, curve, n_eff_rev, windows, dyn)


def _finish(params, parts, ss: _StaticStep, ifit, load_block) -> dict:
    """The params dict's load, inertia-fit report, static model choice, hunting flags and
    warnings (:func:`sanity_warnings`)."""
    params["load"] = load_block or {"model": "none", "order": 0, "sin": [], "cos": []}
    params["inertia_fit"] = _inertia_report(ifit, ss.J_fixed)
    params["fit"]["static_model"] = ss.static_choice
    if ss.static_choice["model"] == "coulomb-viscous":
        params["stribeck"]["model"] = "coulomb-viscous"
    for sq, fl in zip(params["quality"]["segments"], ss.hunting):
        sq["hunting"] = bool(fl)
    params["warnings"] = list(params["inertia_fit"]["warnings"])
    if np.any(ss.hunting):
        hv = sorted({round(abs(float(s.velocity)), 4) for s, h in zip(ss.segs, ss.hunting) if h})
        params["warnings"].append(
            f"segments: the loop hunts at |v| = {hv} (velocity std > 10% of the mean): the "
            "mean friction there is below the friction at the mean speed; stiffen the "
            "position loop or hold longer"
        )
    params["warnings"] += sanity_warnings(params)
    return params


def _simplest_static(static, rows, bias, J_fixed, margin: float = 0.01):
    """The simplest static map the data supports: where the Stribeck fit is degenerate
    (:func:`degenerate_stribeck`: ``fs < fc`` or the exponent ran away), Coulomb + viscous
    replaces it unless the Stribeck class's held-out effort RMS (:func:`heldout_static_rmse`)
    is lower by more than ``margin`` (relative). Returns ``(static, choice dict)``."""
    from .static import degenerate_stribeck, heldout_static_rmse

    why = degenerate_stribeck(static.stribeck)
    if not why:
        return static, {"model": "stribeck", "chosen_by": "not degenerate"}
    rs, rc = heldout_static_rmse(rows, static.stribeck, bias)
    choice = {
        "degenerate": why,
        "heldout_rmse": {"stribeck": rs, "coulomb-viscous": rc},
        "criterion": "held-out effort RMS on 5 interleaved folds of the static rows; "
        f"Coulomb + viscous unless the Stribeck class is lower by more than {margin:.0%}",
    }
    if not rs < (1 - margin) * rc:
        cv = fit_static(rows, bias=bias, with_stribeck=False, robust=True)
        if J_fixed is not None:
            cv = cv._replace(inertia=float(J_fixed), rows=static.rows)
        return cv, {"model": "coulomb-viscous", **choice}
    return static, {"model": "stribeck", **choice}


def sanity_warnings(params: dict) -> list:
    """What must not pass silently: an effort fit worse than the effort's own mean (r^2 < 0,
    with what is likely missing) and holds where the fuzzy model simulated over the logged
    motion is off the measured mean friction by more than 10%."""
    out = []
    q = params.get("quality") or {}
    fit = params.get("fit") or {}
    c_fit = fit.get("cutoff_hz")
    c_val = ((params.get("inertia_fit") or {}).get("validation") or {}).get("cutoff_hz")
    likely = []
    if c_fit and c_val and c_fit > 1.5 * c_val:
        likely.append(
            f"acceleration noise: the filter's {c_fit:.3g} Hz is above the highest cutoff "
            f"where J's acceleration is clean ({c_val:.3g} Hz; pass --cutoff {c_val:.3g})"
        )
    if not (params.get("load") or {}).get("order"):
        likely.append(
            "a position-dependent load (gravity, cogging: --load gravity or --load fourier:N)"
        )
    likely += [
        "a resonance (--resonance HZ)",
        "the effort's unit or sign (--effort-unit; is tau the commanded effort?)",
    ]
    for key, what in (("effort_static", "static"), ("effort_dynamic", "dynamic")):
        r2 = (q.get(key) or {}).get("r2")
        if r2 is not None and not r2 >= 0:
            out.append(
                f"effort fit ({what}) r2 {r2:.3g} < 0: the model explains the effort worse "
                f"than its mean; likely missing: {'; '.join(likely)}"
            )
    bad = []
    for g in q.get("segments") or []:
        f, fm = float(g["friction"]), float(g["fuzzy_model"])
        if abs(fm - f) > 0.1 * abs(f):
            bad.append(f"{g['velocity']:.3g} ({(fm - f) / abs(f):+.0%})")
    if bad:
        out.append(
            "fuzzy model off the holds by more than 10% (simulated over the logged motion, "
            f"mean over each hold) at v = {', '.join(bad)}: the friction there is not what "
            "the model says; check those holds (hunting, creep) or pass --steady-source segments"
        )
    return out


def _inertia_report(ifit, J_fixed):
    if ifit is None:
        how = "fitted with the static map" if J_fixed is None else "given"
        return {"method": how, "warnings": []}
    return {
        "method": "cross-validated robust inverse dynamics (Huber IRLS, bias-compensated "
        "for acceleration noise); among the candidates within the held-out error's noise "
        "(or 1%) of the lowest, the one that determines J best",
        "cutoff_hz": ifit.cutoff,
        "model": ifit.model,
        "validation": {
            "criterion": "held-out torque RMS, largest 1% trimmed, contiguous time blocks",
            "cutoff_hz": ifit.validation_cutoff,
            "rmse": ifit.validation_rmse,
            "idim_ls_rmse": ifit.idim["validation_rmse"],
        },
        "idim_ls": ifit.idim,
        "identifiability": ifit.identifiability,
        "candidates": ifit.candidates,
        "warnings": ifit.warnings,
        "compliance": ifit.compliance,
    }


def _hunting(log, prep, segs, first_row, rel: float = 0.1):
    """Segments whose loop hunts (stick-slip): the velocity at ``c_h = min(fs/5, max(50 Hz,
    4 x cutoff))`` fluctuates around its linear trend by more than ``rel`` of the mean (its
    std, less the encoder noise's share; only where that noise is below a third of it):
    their mean friction is not the friction at the mean velocity (flagged in
    ``quality.segments[].hunting`` and warned about). Returns ``(spread, flags (k,) bool)``:
    ``spread`` the ``(row_index, v)`` samples for :func:`fit_static` (which can fit the mean
    of the map over them; not the default: on the built-in joint the result depended on the
    velocity filter's bandwidth, from -2% at 50 Hz to +3% at 200 Hz)."""
    from .inertia import noise_gains, position_noise
    from .prepare import butter_filtfilt

    if not segs:
        return None, np.zeros(0, bool)
    fs = 1.0 / prep.dt
    ch = min(fs / 5, max(50.0, 4 * prep.cutoff))
    vh = np.gradient(butter_filtfilt(log.q, prep.dt, ch), prep.dt)
    sig_v = noise_gains(prep.dt, ch)[0] * position_noise(log.q, prep.dt)
    ri, sv, flags = [], [], []
    for j, sg in enumerate(segs):
        x = vh[sg.start : sg.stop]
        tt = np.arange(len(x), dtype=float)
        trend = np.polyval(np.polyfit(tt, x, 1), tt)  # a segment may drift slowly
        excess = max(float(np.var(x - trend)) - sig_v**2, 0.0)
        # only where the encoder resolves the fluctuation (its noise below the threshold)
        hunt = bool(np.sqrt(excess) > rel * abs(sg.velocity) > 3 * sig_v)
        flags.append(hunt)
        if hunt:
            ri.append(np.full(len(x), first_row + j))
            sv.append(x)
    if not ri:
        return None, np.asarray(flags)
    return (np.concatenate(ri).astype(int), np.concatenate(sv)), np.asarray(flags)


def _z0(dyn, f_meas, prep):
    p = dyn.fuzzy
    lev = dyn.levels[np.isfinite(dyn.levels)]
    zmax = float(np.max(lev)) / p.sigma0
    return float(np.clip((f_meas[0] - p.d0 * prep.qd[0]) / p.sigma0, -zmax, zmax))


def stribeck_decay(v, vs, delta):
    """``exp(-(|v|/vs)^delta)`` in numpy without overflow: as ``exp(-exp(delta log(|v|/vs)))``
    with the exponent clipped at 700 (where the decay is 0 to double precision anyway); 1 at
    ``v = 0``. ``v``, ``vs`` [rad/s] (m/s); returns the shape of ``v``."""
    av = np.abs(np.asarray(v, float)) / float(vs)
    z = float(delta) * np.log(np.maximum(av, 1e-300))
    return np.where(av > 0, np.exp(-np.exp(np.minimum(z, 700.0))), 1.0)


def _np_level(st, v):
    """``g(v)`` of the static map (numpy: no jit compile per node count)."""
    v = np.asarray(v, float)
    pos = v >= 0
    fc = np.where(pos, st.fc_pos, st.fc_neg)
    fs = np.where(pos, st.fs_pos, st.fs_neg)
    return fc + (fs - fc) * stribeck_decay(v, st.vs, st.delta)


def _steady_on_map(st):
    """``(nodes, v) -> |F_ss(v)|`` of eq. 9 with the levels on the static map ``st`` (numpy:
    triangular memberships are linear interpolation of ``alpha`` over sorted nodes, flat
    outside)."""

    def f(nodes, v):
        nodes = np.asarray(nodes, float)
        v = np.asarray(v, float)
        lev = np.where(nodes != 0, _np_level(st, nodes), 1.0)
        alpha = np.where(nodes != 0, -np.abs(nodes) / lev, 0.0)  # sigma0 = 1 cancels
        a = np.interp(v, nodes, alpha)
        ss = np.where(a < 0, -v / np.where(a < 0, a, -1.0), 0.0) + st.fv * v
        return np.abs(ss)

    return f
