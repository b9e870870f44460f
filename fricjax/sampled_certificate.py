"""The fast per-candidate check of the sampled polytope (the tuner's certificate): cached
open-loop vertices, one batched eigenvalue call per candidate (docs/lmi.md, docs/tune.md)."""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from fricjax.sampled_model import KINDS, default_box
from fricjax.sampled_vertices import (
    VertexSet,
    build_vertices,
    default_nodes,
    gain_ranges,
    spectral_radii,
    subset,
    unstabilizable_nodes,
)


class CertResult(NamedTuple):
    """``ok``: every vertex stable; ``margin = 1 - max spectral radius`` (> 0 iff ok);
    ``rho``: the spectral radius per vertex. Batched: leading axis per candidate.
    ``excluded_nodes``: the nodes left out (no gain stabilizes their frozen model)."""

    ok: Any
    margin: Any
    rho: Any
    excluded_nodes: dict


_CACHE: dict = {}


def _cache_key(kind, gains, joint, box, dt):
    from fricjax.controllers.serialize import gains_to_dict

    d = gains_to_dict(gains)
    for f in ("kp", "kd", "k_p", "k_d"):
        d.pop(f, None)
    return (kind, repr(d), repr(joint), repr(sorted((box or default_box()).items())), dt)


def _eig_groups(vs: VertexSet):
    """Vertices grouped by the states whose rows are zero in ``A`` and ``B`` (eigenvalue 0,
    decoupled: ``det(lambda I - A) = lambda det(lambda I - A_rest)``), with those states
    removed: fewer flops per eigenvalue call."""
    zero = np.all(vs.A == 0, axis=2) & np.all(vs.B == 0, axis=2)  # (m, n)
    groups = []
    for pattern in np.unique(zero, axis=0):
        idx = np.flatnonzero(np.all(zero == pattern, axis=1))
        keep = np.flatnonzero(~pattern)
        sub = subset(vs, np.isin(np.arange(len(vs.node)), idx))
        sub = sub._replace(A=sub.A[:, keep][:, :, keep], B=sub.B[:, keep], C=sub.C[:, :, keep])
        groups.append((idx, keep, sub))
    return groups


def certify_sampled(
    kind: str, gains, joint, box=None, *, dt: float = 1e-3, exclude=True
) -> CertResult:
    """Certify candidate gains over the sampled polytope (frozen nodes x box corners).

    ``kind`` a :data:`fricjax.sampled_model.KINDS` name ("pd", "dob", "proposed"); ``gains``
    one gains NamedTuple, or a list of them that differ only in the gains ``K`` multiplies
    (``kp, kd`` / ``k_p, k_d``): one eigenvalue call for the whole batch. ``joint`` the nominal
    joint, ``box`` name -> relative half-width (default ``default_box()``: +-20 % on every
    parameter of the sampled model), ``dt`` [s]. The open-loop vertices are cached per
    (kind, every other gain, joint, box, dt), so a warm call costs one batched ``eigvals``.

    Certifies: each frozen node model at each box corner has spectral radius < 1. Does not
    certify: switching between nodes, quantization (as a nonlinearity), saturation, points of
    the box between its corners. With ``exclude`` (default), the nodes whose frozen model no
    ``(kp, kd)`` stabilizes (:func:`unstabilizable_nodes`; the synthesis drops the same) are
    left out and named in ``excluded_nodes``; ``exclude`` a collection of node values leaves
    out those (the tuner fixes the set once, from its start, so that one certificate covers
    every candidate and a check costs no search); False none.
    """
    batch = isinstance(gains, (list, tuple)) and not hasattr(gains, "_fields")
    gl = list(gains) if batch else [gains]
    fixed = not isinstance(exclude, bool)
    ex = tuple(sorted(float(v) for v in exclude)) if fixed else exclude
    key = (_cache_key(kind, gl[0], joint, box, dt), ex)
    hit = _CACHE.get(key)
    if hit is None:
        if fixed:  # the left-out nodes are not built at all
            nodes = [v for v in default_nodes(joint, gl[0]) if v not in ex]
            vs = build_vertices(kind, gl[0], joint, box, dt=dt, nodes=nodes)
            bad = {v: math.nan for v in ex}
        else:
            vs = build_vertices(kind, gl[0], joint, box, dt=dt)
            bad = unstabilizable_nodes(vs, None, *gain_ranges(joint)) if exclude else {}
        if bad:
            vs = subset(vs, ~np.isin(vs.node, list(bad)))
        if len(_CACHE) > 32:
            _CACHE.clear()
        hit = _CACHE[key] = (vs, bad, _eig_groups(vs))
    vs, bad, groups = hit
    Ks = np.stack([KINDS[kind].to_K(g) for g in gl])
    rho = np.empty((len(gl), len(vs.node)))
    for idx, _keep, sub in groups:
        rho[:, idx] = spectral_radii(sub, Ks)
    m = 1.0 - rho.max(axis=-1)
    if batch:
        return CertResult(m > 0, m, rho, bad)
    return CertResult(bool(m[0] > 0), float(m[0]), rho[0], bad)
