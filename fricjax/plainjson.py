"""Read fricjax's JSON files and re-check a controller certificate with numpy and json only.

This module imports nothing but the standard library and numpy, so a machine without JAX (a
controller PC, a CI job, a colleague's laptop) can read what ``fricjax identify`` and
``fricjax synthesize`` wrote and check the LMI certificate independently of the code that
solved it. ``import fricjax.plainjson`` runs the package ``__init__`` (which imports JAX to turn
on float64); without JAX, load this one file by path (it loads ``formats.py``, ``schemas.py``
and ``errors.py`` beside it the same way, under names outside the ``fricjax`` package)::

    import importlib.util
    spec = importlib.util.spec_from_file_location("plainjson", "fricjax/plainjson.py")
    plainjson = importlib.util.module_from_spec(spec); spec.loader.exec_module(plainjson)

Formats: docs/formats.md; every file is read and checked through the schemas of
:mod:`fricjax.formats` (numpy and the standard library only). Arrays come back as float64
``numpy.ndarray``; JSON ``null`` inside a numeric list (e.g. the level of the zero node)
becomes ``nan``; the strings ``"inf"`` / ``"-inf"`` (how :func:`fricjax.io.to_jsonable` writes
infinities) become ``inf`` / ``-inf``.

The certificate check (:func:`verify_controller`) is a second, independent implementation of
:func:`fricjax.design.lmi.verify_json`: the bounded-real LMI and the pole-disk LMI are rebuilt here
and their eigenvalues taken with ``numpy.linalg.eigvalsh``; the H-infinity bound is checked by the
Hamiltonian test at ``gamma`` (no eigenvalue on the imaginary axis), not by the norm iteration
``fricjax.design.lmi`` uses.
"""

from __future__ import annotations

import math
import os

import numpy as np

if __package__:  # imported as fricjax.plainjson
    from fricjax import formats
else:  # loaded alone by path: fricjax/formats.py beside it, by path too (no package, no JAX)
    import importlib.util
    import sys

    formats = sys.modules.get("_fricjax_formats")
    if formats is None:
        _here = os.path.dirname(os.path.abspath(__file__))
        _spec = importlib.util.spec_from_file_location(
            "_fricjax_formats", os.path.join(_here, "formats.py")
        )
        formats = importlib.util.module_from_spec(_spec)
        sys.modules["_fricjax_formats"] = formats
        _spec.loader.exec_module(formats)

#: :class:`fricjax.errors.DataError` (loaded by path beside this file when it is loaded alone).
DataError = formats.DataError
PARAMS_FORMAT = formats.tag("params")
#: A (nested) JSON list of numbers as a float64 array (:func:`fricjax.formats.array`).
array = formats.array
_num = formats.number
_EPS = np.finfo(float).eps


def load_params(src) -> dict:
    """A ``fricjax.params/1`` file (``fricjax identify --out``) as a plain dict.

    ``src``: a path or an already parsed dict, read and checked by the params schema
    (:func:`fricjax.formats.read`). Numbers become floats (SI units of its ``units`` block:
    rad, rad/s, N m, kg m^2, N m/rad, N m s/rad, 1/s); ``fuzzy.nodes`` [rad/s], ``fuzzy.alpha``
    [1/s], ``fuzzy.levels`` [N m] become ``(n,)`` arrays (the zero node's level is ``nan``),
    ``steady_state.velocity`` [rad/s] / ``friction`` [N m] ``(201,)`` arrays. Raises
    :class:`DataError` for another format tag, a missing field or a field of the wrong type.
    """
    return formats.read("params", src, what="params", arrays=True)


def load_gains(d: dict) -> dict:
    """A gains dict (``fricjax.controllers.gains_to_dict`` form, ``"kind"`` pd / dob / proposed /
    fuzzy_ff, checked by :func:`fricjax.formats.check`) with its numeric lists as arrays: ``l``
    [rad/(N m s)], ``kappa`` [1/s], ``kappa_prime`` [N m/rad] ``(n,)``, ``fuzzy.nodes`` [rad/s]
    and ``fuzzy.alpha`` [1/s] ``(n,)``."""
    formats.check("gains", d, "gains", "pass a controller block written by fricjax")
    out = {}
    for k, v in d.items():
        if k == "fuzzy" and isinstance(v, dict):
            out[k] = {kk: (array(vv) if kk in ("nodes", "alpha") else vv) for kk, vv in v.items()}
        elif isinstance(v, list):
            out[k] = array(v)
        elif isinstance(v, (int, float)) and not isinstance(v, bool):
            out[k] = float(v)
        else:
            out[k] = v
    return out


def load_controller(src) -> dict:
    """A ``controller.json`` (``fricjax synthesize --out``) as a plain dict of numpy arrays.

    Read and checked by the controller schema (:func:`fricjax.formats.read`, with the fields of
    the certificate required). Returns the file's keys with ``K (nu, n)``, ``P (n, n)``,
    ``gamma`` (float), ``max_pole`` [rad/s] and ``gain_bound`` (``inf`` when the file has
    ``null``), and the vertices stacked: ``A (m, n, n)``, ``B1 (m, n, nw)``, ``B2 (m, n, nu)``,
    ``C1 (p, n)``, ``D2 (p, nu)``, ``D1 (p, nw)``; ``controller`` is :func:`load_gains` of the
    gains block (or None). With the built-in joint: ``n = 3`` (state ``(z_hat, e, e_dot)`` in
    rad, rad, rad/s), ``m = 28``.
    """
    d = formats.read("controller", src, what="controller", need=formats.CERTIFICATE)
    verts = d["vertices"]
    out = dict(d)
    try:
        out["A"] = np.stack([array(v["A"]) for v in verts])
        out["B1"] = np.stack([array(v["B1"]) for v in verts])
        out["B2"] = np.stack([array(v["B2"]) for v in verts])
        out["C1"] = array(verts[0]["C1"])
        p, nu, nw = out["C1"].shape[0], out["B2"].shape[2], out["B1"].shape[2]
        out["D2"] = array(verts[0]["D2"]) if "D2" in verts[0] else np.zeros((p, nu))
        out["D1"] = array(verts[0]["D1"]) if "D1" in verts[0] else np.zeros((p, nw))
        out["K"] = array(d["K"]).reshape(nu, -1)
        out["P"] = array(d["P"])
    except (KeyError, TypeError, ValueError, IndexError) as err:
        raise DataError(
            f"controller.vertices: expected A, B1, B2, C1 matrices of one shape per vertex, got "
            f"an error ({err!r}); regenerate the file with fricjax synthesize"
        ) from None
    out["gamma"] = _num(d["gamma"])
    out["max_pole"] = math.inf if d.get("max_pole") is None else float(d["max_pole"])
    out["gain_bound"] = math.inf if d.get("gain_bound") is None else float(d["gain_bound"])
    ctrl = d.get("controller")
    out["controller"] = None if ctrl is None else load_gains(ctrl)
    return out


def _brl(A, B1, B2, C1, D2, D1, P, Y, g):
    """Bounded-real LMI matrix of one vertex at ``P``, ``Y = K P``, ``g = gamma^2``."""
    nw, p = B1.shape[1], C1.shape[0]
    M = A @ P + B2 @ Y
    CP = C1 @ P + D2 @ Y
    return np.block(
        [
            [M + M.T, B1, CP.T],
            [B1.T, -np.eye(nw), D1.T],
            [CP, D1, -g * np.eye(p)],
        ]
    )


def hinf_below(A, B, C, D, gamma) -> bool:
    """True if ``||C (sI - A)^-1 B + D||_inf < gamma`` for a Hurwitz ``A (n, n)``, ``B (n, nw)``,
    ``C (p, n)``, ``D (p, nw)`` (Hamiltonian test: ``sigma_max(D) < gamma`` and no eigenvalue of
    the Hamiltonian within ``1e-9 max|eig(A)|`` of the imaginary axis)."""
    if np.linalg.norm(D, 2) >= gamma:
        return False
    R = gamma**2 * np.eye(D.shape[1]) - D.T @ D
    Ri = np.linalg.inv(R)
    Ah = A + B @ Ri @ D.T @ C
    H = np.block([[Ah, B @ Ri @ B.T], [-C.T @ (np.eye(C.shape[0]) + D @ Ri @ D.T) @ C, -Ah.T]])
    ev = np.linalg.eigvals(H)
    scale = max(1.0, float(np.max(np.abs(np.linalg.eigvals(A)))))
    return not np.any(np.abs(ev.real) <= 1e-9 * scale)


def verify_controller(src) -> dict:
    """Re-check the certificate of a ``controller.json`` with numpy only.

    ``src``: a path, the raw dict or :func:`load_controller`'s dict. Checks, for every vertex
    ``i`` at ``Y = K P``: ``P`` symmetric positive definite; the largest eigenvalue of the
    bounded-real LMI below ``-100 N eps ||LMI||_2`` (strict beyond rounding); with a finite
    ``max_pole`` [rad/s] the pole-disk LMI likewise and ``|eig(A_i + B2_i K)| <= max_pole``;
    ``A_i + B2_i K`` Hurwitz; ``||(A_i + B2_i K, B1_i, C1 + D2 K, D1)||_inf < gamma`` by the
    Hamiltonian test; ``||K||_2 <= gain_bound``.

    Returns ``{"ok": bool, "reasons": [str], "lmi_max_eig": (m,), "pole_lmi_max_eig": (m,),
    "p_min_eig": float, "max_real": (m,) [1/s], "pole_radius": (m,) [rad/s],
    "hinf_below_gamma": (m,) bool, "gain_norm": float}``.
    """
    try:  # null, strings or ragged lists: a reason, never an exception
        d = src if isinstance(src, dict) and "A" in src else load_controller(src)
        A, B1, B2, C1, D2, D1 = (
            np.asarray(d[k], float) for k in ("A", "B1", "B2", "C1", "D2", "D1")
        )
        K, P, gamma = np.asarray(d["K"], float), np.asarray(d["P"], float), float(d["gamma"])
        max_pole, gain_bound = float(d["max_pole"]), float(d["gain_bound"])
        if A.ndim != 3 or A.shape[1] != A.shape[2]:
            raise ValueError(f"A has shape {A.shape}")
    except (TypeError, ValueError, KeyError) as err:
        why = f"the certificate's matrices are not finite numbers of matching shapes ({err})"
        return {"ok": False, "reasons": [why], "lmi_max_eig": np.zeros(0),
                "pole_lmi_max_eig": np.zeros(0), "p_min_eig": math.nan, "max_real": np.zeros(0),
                "pole_radius": np.zeros(0), "hinf_below_gamma": np.zeros(0, bool),
                "gain_norm": math.nan}  # fmt: skip
    m, n = A.shape[0], A.shape[1]
    reasons = []
    nanv = np.full(m, np.nan)
    report = {
        "ok": False,
        "reasons": reasons,
        "lmi_max_eig": nanv,
        "pole_lmi_max_eig": nanv,
        "p_min_eig": math.nan,
        "max_real": nanv,
        "pole_radius": nanv,
        "hinf_below_gamma": np.zeros(m, bool),
        "gain_norm": math.nan,
    }
    if not (np.all(np.isfinite(K)) and np.all(np.isfinite(P)) and math.isfinite(gamma)):
        reasons.append("no certificate: K, P or gamma is not finite")
        return report
    if P.shape != (n, n) or np.max(np.abs(P - P.T)) > 1e-9 * max(1.0, np.max(np.abs(P))):
        reasons.append("P is not a symmetric (n, n) matrix")
        return report
    P = 0.5 * (P + P.T)
    Y = K @ P
    lmi, pole_lmi = np.empty(m), np.full(m, -np.inf)
    for i in range(m):
        L = _brl(A[i], B1[i], B2[i], C1, D2, D1, P, Y, gamma**2)
        floor = 100 * L.shape[0] * _EPS * np.linalg.norm(L, 2)
        lmi[i] = np.linalg.eigvalsh(L)[-1] + floor  # > 0 means "not negative beyond rounding"
        if math.isfinite(max_pole):
            M = A[i] @ P + B2[i] @ Y
            R = np.block([[-max_pole * P, M], [M.T, -max_pole * P]])
            pole_lmi[i] = np.linalg.eigvalsh(R)[-1] + 100 * R.shape[0] * _EPS * np.linalg.norm(R, 2)
    report["lmi_max_eig"], report["pole_lmi_max_eig"] = lmi, pole_lmi
    if np.any(lmi >= 0):
        reasons.append(
            f"bounded-real LMI not negative at vertices {np.flatnonzero(lmi >= 0).tolist()}"
        )
    if np.any(pole_lmi >= 0):
        reasons.append(
            f"pole-disk LMI not negative at vertices {np.flatnonzero(pole_lmi >= 0).tolist()}"
        )
    p_min = float(np.linalg.eigvalsh(P)[0])
    report["p_min_eig"] = p_min
    if p_min <= 100 * n * _EPS * np.linalg.norm(P, 2):
        reasons.append(f"P is not positive definite (min eig {p_min:.3g})")
    Acl = A + B2 @ K
    ev = np.linalg.eigvals(Acl)
    report["max_real"] = np.max(ev.real, axis=1)
    report["pole_radius"] = np.max(np.abs(ev), axis=1)
    unstable = np.flatnonzero(report["max_real"] >= 0)
    if unstable.size:
        reasons.append(f"closed loop unstable at vertices {unstable.tolist()}")
    if math.isfinite(max_pole) and np.any(report["pole_radius"] > max_pole * (1 + 1e-9)):
        reasons.append(f"closed-loop pole beyond {max_pole} rad/s")
    Ccl = C1 + D2 @ K
    below = np.array(
        [report["max_real"][i] < 0 and hinf_below(Acl[i], B1[i], Ccl, D1, gamma) for i in range(m)]
    )
    report["hinf_below_gamma"] = below
    if not np.all(below):
        reasons.append(
            f"H-infinity norm not below gamma at vertices {np.flatnonzero(~below).tolist()}"
        )
    gnorm = float(np.linalg.norm(K, 2))
    report["gain_norm"] = gnorm
    if math.isfinite(gain_bound) and gnorm > gain_bound * (1 + 1e-9):
        reasons.append(f"||K||_2 = {gnorm:.6g} above gain_bound {gain_bound:.6g}")
    report["ok"] = not reasons
    return report


def _canon(x):
    """``x`` as the JSON value it is written as (:func:`fricjax.io.to_jsonable`'s rules: NaN
    ``null``, infinities ``"inf"``/``"-inf"``, tuples and arrays lists, keys strings)."""
    if isinstance(x, dict):
        return {str(k): _canon(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_canon(v) for v in x]
    if isinstance(x, (str, bool)) or x is None:
        return x
    if isinstance(x, (int, np.integer)):
        return int(x)
    a = np.asarray(x)
    if a.ndim:
        return [_canon(v) for v in a]
    if a.dtype == bool:
        return bool(a)
    v = float(a)
    return v if math.isfinite(v) else (None if math.isnan(v) else ("inf" if v > 0 else "-inf"))


def certificate_digest(d: dict) -> str:
    """SHA-256 (hex) of what a certificate is bound to: the file's ``status``, its
    ``"controller"`` gains block and its ``"sampled"`` block without ``"digest"``, as canonical
    JSON (sorted keys, no spaces, floats by ``repr``: an exact round trip). Written by
    :func:`bind`; any edit of the gains, ``sampled.K``, a vertex, ``P`` or a status changes it.
    An integrity check against edits and truncation, not a signature: whoever can write the
    file can recompute it (the numeric checks of :func:`verify_sampled` still apply)."""
    import hashlib
    import json

    smp = {k: v for k, v in (d.get("sampled") or {}).items() if k != "digest"}
    body = {"status": d.get("status"), "controller": d.get("controller"), "sampled": smp}
    text = json.dumps(_canon(body), sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def tuned_digest(d: dict) -> str:
    """SHA-256 (hex) binding a tuned file's ``"certificate"`` block (without its ``"digest"``)
    to its ``"controller"`` gains block and, where it has one, its ``"plant"`` block (the joint
    the certificate is rebuilt on), as :func:`certificate_digest`."""
    import hashlib
    import json

    cert = {k: v for k, v in (d.get("certificate") or {}).items() if k != "digest"}
    body = {"controller": d.get("controller"), "certificate": cert}
    if "plant" in d:
        body["plant"] = d["plant"]
    text = json.dumps(_canon(body), sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def bind(d: dict) -> dict:
    """``d`` (a controller file's dict with a ``"sampled"`` block) with
    ``sampled.digest = certificate_digest(d)``; returns ``d``."""
    if isinstance(d.get("sampled"), dict):
        d["sampled"]["digest"] = certificate_digest(d)
    return d


def _gains_K(c: dict):
    """``K (1, 2)`` of a gains block: ``-(f_0, f_1)`` of its kind's feedback gains
    (the ``"feedback"`` of :data:`fricjax.formats.GAINS`: ``kp, kd`` of pd and dob, ``k_p, k_d``
    of proposed and fuzzy_ff); None for a kind without."""
    names = formats.GAINS.get(c.get("kind"), {}).get("feedback")
    if names is None or not all(isinstance(c.get(n), (int, float)) for n in names):
        return None
    return -np.array([[float(c[names[0]]), float(c[names[1]])]])


def binding_reasons(d: dict) -> list:
    """Why the certificate of the controller file ``d`` is not bound to its gains (empty when
    it is): the digest (:func:`certificate_digest`), ``sampled.K`` against the gains block's
    feedback gains, and the statuses against the presence of gains."""
    reasons = []
    smp, ctrl = d.get("sampled"), d.get("controller")
    st, sst = d.get("status"), (smp or {}).get("status")
    certified = sst == "optimal" and (st in (None, "optimal"))
    if ctrl is not None and not certified:
        reasons.append(
            f"status {st!r} / sampled.status {sst!r} with gains: a file whose synthesis failed "
            "holds no gains"
        )
    if ctrl is None and certified:
        reasons.append("status optimal but no controller gains")
    if "digest" not in (smp or {}):
        reasons.append("no sampled.digest: the certificate is not bound to the gains")
    elif smp["digest"] != certificate_digest(d):
        reasons.append(
            "sampled.digest does not match the gains, vertices and P (the file was edited)"
        )
    if isinstance(ctrl, dict) and smp and smp.get("K") is not None:
        Kg = _gains_K(ctrl)
        Ks = np.asarray(smp["K"], float)
        if Kg is not None and (Ks.shape != Kg.shape or not np.allclose(Ks, Kg, rtol=1e-12)):
            reasons.append(f"sampled.K {Ks.tolist()} is not the gains' feedback {Kg.tolist()}")
    return reasons


def _square(x, n: int):
    """``x`` as a finite float64 ``(n, n)`` matrix, or None (null, a string, a ragged or a
    non-finite list): a malformed certificate is a reason, never an exception."""
    try:
        M = array(x)
    except (TypeError, ValueError):
        return None
    return M if M.shape == (n, n) and np.all(np.isfinite(M)) else None


def _common_check(P, A, margin):
    """``(p_min, min_eig (m,))``: the least eigenvalue of ``P`` relative to ``||P||_2`` and, per
    vertex, of ``(1 - margin) P - A_k' P A_k`` relative to ``||P||_2`` minus the rounding floor
    ``100 n eps max(1, ||A_k||_2)^2`` (numpy ``eigvalsh`` only)."""
    n = P.shape[0]
    P = 0.5 * (P + P.T)
    pn = np.linalg.norm(P, 2)
    pe = np.linalg.eigvalsh(P)
    L = (1.0 - margin) * P - np.swapaxes(A, 1, 2) @ P @ A
    L = 0.5 * (L + np.swapaxes(L, 1, 2))
    floor = 100 * n * _EPS * np.maximum(1.0, np.linalg.norm(A, 2, axis=(1, 2))) ** 2
    return float(pe[0] / pn - 100 * n * _EPS), np.linalg.eigvalsh(L)[:, 0] / pn - floor


def verify_sampled(src) -> dict:
    """Re-check the ``"sampled"`` certificate of a ``controller.json`` with numpy only.

    ``src``: a path, the file's dict, or its ``"sampled"`` block. For every vertex ``k``:
    the spectral radius of ``A_cl,k`` (``numpy.linalg.eigvals``) below 1; the common
    certificate ``P.common`` where the file has one: ``eigvalsh(P) > 0`` and ``eigvalsh((1 -
    margin) P - A_cl,k' P A_cl,k) > 0`` beyond rounding (quadratic stability of the polytope:
    every blend and switching sequence); the frozen-vertex certificates ``P.per_vertex[k]``:
    ``eigvalsh(P_k) > 0`` and ``eigvalsh(P_k - A_cl,k P_k A_cl,k^T) > 0`` (each frozen vertex
    alone). Given the whole file (not its block alone), also that the certificate is bound to
    the gains (:func:`binding_reasons`: digest, ``sampled.K``, statuses).

    Returns ``{"ok": bool, "reasons": [str], "certificate": "common" | "frozen-vertex
    stability" | None, "rho": (m,), "lmi_min_eig": (m,), "p_min_eig": (m,), "common_min_eig":
    (m,) or None, "n_vertices": m, "predicted_chatter": float}``.
    """
    full = None
    if isinstance(src, dict) and "sampled" not in src:
        d = src  # the "sampled" block itself
    else:
        full = formats.read("controller", src, what="controller", need=("sampled",))
        d = full["sampled"]
    fix = "write the file with fricjax synthesize"
    formats.require(d, formats.SAMPLED_CERTIFICATE, "sampled", fix)
    formats.check(formats.SAMPLED, d, "sampled", fix)
    reasons = [] if full is None else binding_reasons(full)
    verts = d["vertices"]
    Pd = d["P"] if isinstance(d["P"], dict) else {"per_vertex": d["P"]}
    Ps = Pd.get("per_vertex", [])
    empty = {
        "rho": np.zeros(0),
        "lmi_min_eig": np.zeros(0),
        "p_min_eig": np.zeros(0),
        "common_min_eig": None,
        "n_vertices": 0,
        "predicted_chatter": _num(d.get("predicted_chatter")),
        "certificate": None,
    }
    if (
        not isinstance(verts, list)
        or not verts
        or any(not isinstance(v, dict) or "A_cl" not in v for v in verts)
    ):
        why = [f"no certificate (status {d.get('status')}: {d.get('binding')})"]
        return {"ok": False, "reasons": reasons + why, **empty}
    try:
        A = np.stack([array(v["A_cl"]) for v in verts])
        if A.ndim != 3 or A.shape[1] != A.shape[2] or not np.all(np.isfinite(A)):
            raise ValueError(f"shape {A.shape}")
    except (TypeError, ValueError) as err:  # null, strings, ragged or unequal shapes
        why = [f"sampled.vertices: A_cl are not finite square matrices of one shape ({err})"]
        return {"ok": False, "reasons": reasons + why, **empty}
    m, n = A.shape[0], A.shape[1]
    rho = np.max(np.abs(np.linalg.eigvals(A)), axis=1)
    lmi = np.full(m, np.nan)
    pmin = np.full(m, np.nan)
    if not isinstance(Ps, list) or len(Ps) != m:
        reasons.append(f"{len(Ps) if isinstance(Ps, list) else 'no'} certificates for {m} vertices")
    else:
        bad = [k for k in range(m) if _square(Ps[k], n) is None]
        if bad:
            reasons.append(f"sampled.P.per_vertex: not finite ({n}, {n}) matrices at {bad[:10]}")
        for k in (k for k in range(m) if k not in bad):
            P = _square(Ps[k], n)
            P = 0.5 * (P + P.T)
            L = P - A[k] @ P @ A[k].T
            L = 0.5 * (L + L.T)
            pe = np.linalg.eigvalsh(P)[0]
            le = np.linalg.eigvalsh(L)[0]
            pmin[k] = pe - 100 * n * _EPS * np.linalg.norm(P, 2)
            lmi[k] = (
                le - 100 * n * _EPS * np.linalg.norm(L, 2) * max(1.0, np.linalg.norm(A[k], 2)) ** 2
            )
        if np.any(~(pmin > 0)):
            reasons.append(
                f"P not positive definite at vertices {np.flatnonzero(~(pmin > 0)).tolist()[:10]}"
            )
        if np.any(~(lmi > 0)):
            reasons.append(
                "P - A P A^T not positive definite at vertices "
                f"{np.flatnonzero(~(lmi > 0)).tolist()[:10]}"
            )
    if np.any(rho >= 1):
        reasons.append(f"spectral radius >= 1 at vertices {np.flatnonzero(rho >= 1).tolist()[:10]}")
    cmin, claim = None, d.get("certificate")
    if Pd.get("common") is not None:
        margin = _num(Pd.get("margin", 0.0))
        P = _square(Pd["common"], n)
        if P is None or not (0 <= margin < 1):
            reasons.append(f"P.common is not a finite ({n}, {n}) matrix with margin in [0, 1)")
        else:
            p0, cmin = _common_check(P, A, margin)
            if not p0 > 0:
                reasons.append(f"P.common is not positive definite (min eig {p0:.3g})")
            if np.any(~(cmin > 0)):
                bad = np.flatnonzero(~(cmin > 0)).tolist()[:10]
                reasons.append(f"(1 - margin) P - A' P A not positive definite at vertices {bad}")
    elif claim == "common":
        reasons.append('certificate "common" but no P.common')
    got = "common" if cmin is not None else "frozen-vertex stability"
    if claim is not None and claim != got:
        reasons.append(f"certificate {claim!r} but the file holds {got!r}")
    return {
        "ok": not reasons,
        "reasons": reasons,
        "certificate": got,
        "rho": rho,
        "lmi_min_eig": lmi,
        "p_min_eig": pmin,
        "common_min_eig": cmin,
        "n_vertices": m,
        "predicted_chatter": _num(d.get("predicted_chatter")),
    }
