"""Certificates as JSON: ``controller_json`` (K, P, gamma, the vertices) and ``verify_json`` (re-
verify a file).
"""

from __future__ import annotations

import math

import numpy as np

from fricjax import formats
from fricjax.design.lmi.blocks import HinfResult, VerifyReport, _Settings
from fricjax.design.lmi.verification import _verify_arrays
from fricjax.design.lmi.vertices import Vertices, _check_vertices
from fricjax.errors import ShapeError, message

__all__ = ["controller_json", "verify_json"]


# ----------------------------------------------------------------------------------------------
# JSON certificate
# ----------------------------------------------------------------------------------------------


def controller_json(result: HinfResult, vertices: Vertices) -> dict:
    """A plain-JSON certificate: ``K``, ``P``, ``gamma``, ``status``, settings and the vertices.

    Nested lists of floats, so :func:`verify_json` (or any numpy script) can re-check it.
    ``max_pole`` is the disk radius when the disk applies to every vertex (else null, and
    ``pole_disk = {"radius", "vertices"}`` names the vertices that carry it); ``gain_bound`` a
    scalar ``||K||_2`` bound (or null), ``gain_max`` the per-state scales of the ellipsoidal
    bound ``||K diag(1/gain_max)||_2 <= 1`` (or null).
    """
    v = _check_vertices(vertices)

    def lst(a):
        return np.asarray(a, float).tolist()

    finite_mp = math.isfinite(result.max_pole)
    return {
        "K": lst(result.K),
        "P": lst(result.P),
        "gamma": float(result.gamma),
        "status": result.status,
        "solver": result.solver,
        "margin": float(result.margin),
        "max_pole": float(result.max_pole) if finite_mp and result.pole_vertices is None else None,
        "pole_disk": (
            {"radius": float(result.max_pole), "vertices": list(result.pole_vertices)}
            if finite_mp and result.pole_vertices is not None
            else None
        ),
        "gain_bound": None if math.isinf(result.gain_bound) else float(result.gain_bound),
        "gain_max": None if result.gain_max is None else [float(x) for x in result.gain_max],
        "verified": bool(result.verified),
        "vertices": [
            {
                "A": lst(v.A[i]),
                "B1": lst(v.B1[i]),
                "B2": lst(v.B2[i]),
                "C1": lst(v.C1),
                "D2": lst(v.D2),
                "D1": lst(v.D1),
            }
            for i in range(v.A.shape[0])
        ],
    }


def verify_json(d: dict) -> VerifyReport:
    """Re-check a :func:`controller_json` dict with numpy only (same tests as :func:`verify`),
    after the controller schema's checks (:func:`fricjax.formats.read`, the certificate's fields
    required: what :func:`fricjax.plainjson.load_controller` checks)."""
    formats.read("controller", d, what="certificate", need=formats.CERTIFICATE)
    try:
        verts = d["vertices"]
        A = np.array([x["A"] for x in verts], float)
        B1 = np.array([x["B1"] for x in verts], float)
        B2 = np.array([x["B2"] for x in verts], float)
        C1 = np.array(verts[0]["C1"], float)
        D2 = np.array(verts[0].get("D2", np.zeros((C1.shape[0], B2.shape[2]))), float)
        D1 = np.array(verts[0].get("D1", np.zeros((C1.shape[0], B1.shape[2]))), float)
        K, P, gamma = np.array(d["K"], float), np.array(d["P"], float), float(d["gamma"])
        n = A.shape[1]
        mp, pv = math.inf, None
        if d.get("max_pole") is not None:
            mp = float(d["max_pole"])
        elif d.get("pole_disk") is not None:
            mp = float(d["pole_disk"]["radius"])
            pv = tuple(int(i) for i in d["pole_disk"]["vertices"])
        gb = math.inf if d.get("gain_bound") is None else float(d["gain_bound"])
        gmax = None
        if d.get("gain_max") is not None:
            gmax = np.array(d["gain_max"], float)
        elif math.isfinite(gb):
            gmax = np.full(n, gb)
    except (KeyError, TypeError, IndexError, ValueError) as exc:
        raise ShapeError(
            message("certificate", "a dict from controller_json", repr(exc), "regenerate it")
        ) from exc
    st = _Settings(gamma, mp, pv, gb, gmax, float(d.get("margin", 1e-6)))
    return _verify_arrays(A, B1, B2, C1, D2, D1, K, P, gamma, 0.0, st, 1e-9)
