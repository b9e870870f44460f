"""The sampled certificate as JSON: the ``"sampled"`` block of controller.json and tuned.json.

Written so that :func:`fricjax.plainjson.verify_sampled` checks it with numpy alone: the closed
loop of every vertex in balanced coordinates, the per-vertex Lyapunov matrices (frozen-vertex
stability) and, where one exists, the common ``P`` (docs/formats.md, docs/lmi.md).
"""

from __future__ import annotations

import numpy as np

from fricjax.design.common_lyapunov import DEFAULT_MARGIN, common_lyapunov


def _r(x, digits=17):
    """Nested lists of ``x`` at ``digits`` significant digits (17: exact round trip)."""
    a = np.asarray(x, float)
    return np.vectorize(lambda v: float(f"{v:.{digits}g}"))(a).tolist() if a.size else a.tolist()


def sampled_json(res, *, kind: str, common: bool = True, margin: float | None = None) -> dict:
    """The ``"sampled"`` block of controller.json (numpy-checkable, docs/formats.md) of a
    :class:`fricjax.design.lmi_sampled.SampledResult` ``res``.

    ``vertices[k].A_cl`` is the closed loop of vertex ``k`` in the balanced coordinates
    ``x_hat = diag(s)^-1 T x`` of ``coordinates`` (``T``, ``s``; ``state`` names ``x``). Two
    certificates there:

    * ``P.common`` (with ``common``; :func:`fricjax.design.common_lyapunov.common_lyapunov`): one
      ``P``
      with ``P > 0`` and ``A_cl,k' P A_cl,k - (1 - margin) P < 0`` at every vertex, which proves
      stability for every blend and switching sequence of the nodes and every plant in the
      corners' hull (quadratic stability); ``null`` with ``P.common_status`` "infeasible" where
      none exists (then ``certificate`` is "frozen-vertex stability", never "common");
    * ``P.per_vertex[k]`` (frozen-vertex stability): ``P_k > 0`` and ``P_k - A_cl,k P_k
      A_cl,k^T > 0``, which proves only that each frozen vertex has spectral radius < 1.
    """
    margin = DEFAULT_MARGIN if margin is None else float(margin)
    vs = res.vertices
    K = np.asarray(res.K, float)
    ok = bool(np.all(np.isfinite(K))) and res.status == "optimal"
    coords = res.info.get("coordinates")
    verts, Ps = [], []
    pblock = {"per_vertex": Ps, "common": None, "margin": margin, "common_status": "not solved"}
    if ok:
        Acl = res.info["A_cl_hat"]
        for k in range(len(vs.node)):
            verts.append(
                {
                    "node": float(vs.node[k]),
                    "corner": {a: float(b) for a, b in vs.corner[k].items()},
                    "A_cl": _r(Acl[k]),
                }
            )
        Ps += [_r(P) for P in res.P]
        coords = {"T": _r(coords["T"]), "s": _r(coords["s"])}
        if common:
            # solved on the stored (rounded) matrices: what the file's reader checks
            cp_ = common_lyapunov(np.stack([np.asarray(v["A_cl"]) for v in verts]), margin)
            pblock.update(
                common=None if cp_.P is None else _r(cp_.P),
                common_status=cp_.status,
                kappa=cp_.kappa,
                solver=cp_.solver,
                solve_seconds=cp_.seconds,
            )
    info = {k: v for k, v in res.info.items() if k not in ("coordinates", "A_cl_hat")}
    have_common = pblock["common"] is not None
    return {
        "kind": kind,
        "dt": vs.dt,
        "state": list(vs.names),
        "y": ["e", "v"],
        "K": K.tolist(),
        "status": res.status,
        "binding": res.binding,
        "rho_max": float(np.max(res.rho)) if ok else None,
        "coordinates": None if not ok else {k: v for k, v in coords.items()},
        "vertices": verts,
        "certificate": "common" if have_common else ("frozen-vertex stability" if ok else None),
        "P": pblock,
        "lmi": (
            "common: P > 0 and A_cl,k^T P A_cl,k - (1 - margin) P < 0 at every vertex k; "
            "per_vertex (frozen-vertex stability): P_k > 0 and P_k - A_cl,k P_k A_cl,k^T > 0"
        ),
        "predicted_chatter": res.predicted_chatter,
        "predicted_error_h2": res.predicted_error,
        "info": info,
    }
