"""The fast per-candidate check of the sampled polytope (the tuner's certificate): cached
open-loop vertices, one batched eigenvalue call per candidate (docs/lmi.md, docs/tune.md)."""

from __future__ import annotations

import contextlib
import contextvars
import math
import time
from typing import Any, NamedTuple

import numpy as np

from fricjax.controllers.serialize import gains_from_dict, gains_to_dict
from fricjax.design.common_lyapunov import DEFAULT_MARGIN, check, common_lyapunov, largest_width
from fricjax.design.sampled_model import KINDS, box_entry, box_sides, default_box
from fricjax.design.sampled_vertices import (
    VertexSet,
    _hat_closed,
    _scales,
    build_vertices,
    closed_loops,
    default_nodes,
    gain_ranges,
    spectral_radii,
    subset,
    transform,
    unstabilizable_nodes,
)
from fricjax.errors import DataError, message
from fricjax.params import plant_joint
from fricjax.plainjson import tuned_digest, verify_controller, verify_sampled
from fricjax.plant import paper_joint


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

    d = gains_to_dict(gains)
    for f in ("kp", "kd", "k_p", "k_d"):
        d.pop(f, None)
    return (kind, repr(d), repr(joint), repr(sorted((box or default_box(joint=joint)).items())), dt)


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
    kind: str, gains, joint, box=None, *, dt: float = 1e-3, exclude=True, nodes=None
) -> CertResult:
    """Certify candidate gains over the sampled polytope (frozen nodes x box corners).

    ``kind`` a :data:`fricjax.design.sampled_model.KINDS` name ("pd", "dob", "proposed"); ``gains``
    one gains NamedTuple, or a list of them that differ only in the gains ``K`` multiplies
    (``kp, kd`` / ``k_p, k_d``): one eigenvalue call for the whole batch. ``joint`` the nominal
    joint, ``box`` name -> relative half-width (default ``default_box()``: +-20 % on every
    parameter of the sampled model), ``dt`` [s], ``nodes`` the operating nodes [rad/s] (default
    :func:`fricjax.design.sampled_vertices.default_nodes`: the gains' fuzzy nodes, else the
    paper's seven; on an identified joint its identified nodes). The open-loop vertices are
    cached per (kind, every other gain, joint, box, dt, nodes), so a warm call costs one batched
    ``eigvals``.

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
    nodes = tuple(float(v) for v in (default_nodes(joint, gl[0]) if nodes is None else nodes))
    key = (_cache_key(kind, gl[0], joint, box, dt), ex, nodes)
    hit = _CACHE.get(key)
    if hit is None:
        if fixed:  # the left-out nodes are not built at all
            kept = [v for v in nodes if v not in ex]
            vs = build_vertices(kind, gl[0], joint, box, dt=dt, nodes=kept)
            bad = {v: math.nan for v in ex}
        else:
            vs = build_vertices(kind, gl[0], joint, box, dt=dt, nodes=nodes)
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


# --- one Lyapunov matrix for the whole polytope (fricjax.design.common_lyapunov) -----------------


def balanced_closed_loops(vs: VertexSet, K):
    """``(A_hat (m, n, n), T (n, n), s (n,))``: the closed loops ``A + B K C`` of ``vs`` in the
    coordinates the certificate is stored in, ``x_hat = diag(s)^-1 T x`` (the open-loop
    balancing of :func:`fricjax.design.sampled_vertices.transform`, then the closed loop balanced
    again, so that the Lyapunov inequalities are well conditioned)."""

    tv = transform(vs)
    Acl = _hat_closed(tv, np.asarray(K, float).reshape(1, 1, 2))[0]
    d = _scales(Acl, np.flatnonzero(vs.nominal))
    return Acl / d[None, :, None] * d[None, None, :], tv.T, tv.s * d


def _scaled_box(box: dict, t: float) -> dict:
    return {k: box_entry(*(t * x for x in box_sides(w))) for k, w in box.items()}


def common_next_best(
    kind: str, gains, joint, box=None, *, dt: float = 1e-3, nodes=None, margin=None, tol=0.1
) -> dict:
    """Where no common ``P`` exists on the design's polytope, the next best, measured: the
    largest node set whose nominal models share one (nodes dropped one at a time, the one in
    most pairs without a common ``P`` first), and, for that set, the largest fraction ``t`` of
    the box (every half-width times ``t``, bisection to ``tol``) for which one exists. ``dt``
    [s], ``nodes`` ``(n,)`` [rad/s] (default the gains' fuzzy nodes), ``margin`` [-]. Returns
    ``{"nodes", "dropped_nodes", "box_fraction" (None: not even the nominal models), "box",
    "tried": [[t, feasible], ...], "seconds"}``."""

    t0 = time.perf_counter()
    margin = DEFAULT_MARGIN if margin is None else float(margin)
    box = default_box(joint=joint) if box is None else dict(box)
    nodes = list(default_nodes(joint, gains) if nodes is None else nodes)
    K = KINDS[kind].to_K(gains)

    def loops(nd, bx):
        return balanced_closed_loops(build_vertices(kind, gains, joint, bx, dt=dt, nodes=nd), K)[0]

    def feasible(nd, bx):
        return common_lyapunov(loops(nd, bx), margin).status == "feasible"

    keep, dropped = list(nodes), []
    while keep and not feasible(keep, {}):
        bad = {v: 0 for v in keep}
        for i, a in enumerate(keep):
            for b in keep[i + 1 :]:
                if not feasible([a, b], {}):
                    bad[a] += 1
                    bad[b] += 1
        worst = max(keep, key=lambda v: (bad[v], abs(v) == 0.0))
        keep.remove(worst)
        dropped.append(worst)
    if not keep:
        return {
            "nodes": [],
            "dropped_nodes": dropped,
            "box_fraction": None,
            "box": None,
            "tried": [],
            "seconds": time.perf_counter() - t0,
        }
    t, tried = largest_width(lambda f: f == 0 or feasible(keep, _scaled_box(box, f)), 1.0, tol=tol)
    return {
        "nodes": keep,
        "dropped_nodes": dropped,
        "box_fraction": t,
        "box": None if t is None else _scaled_box(box, t),
        "tried": [[float(a), bool(b)] for a, b in tried],
        "seconds": time.perf_counter() - t0,
    }


# --- every command that runs a controller file checks its certificate first ---------------

#: Off inside :func:`unchecked` (``--no-certificate-check``): the loaders then skip
#: :func:`require_certificate`.
_CHECK = contextvars.ContextVar("fricjax_certificate_check", default=True)


@contextlib.contextmanager
def unchecked():
    """Run a block without the controller-file certificate check (``--no-certificate-check``)."""
    tok = _CHECK.set(False)
    try:
        yield
    finally:
        _CHECK.reset(tok)


def require_certificate(d: dict, where: str = "controller file") -> None:
    """Refuse a controller or tuned file whose certificate does not hold or is not bound to its
    gains; the one check every command that runs a controller file makes
    (:func:`fricjax.runner.load_gains`, :func:`fricjax.design.synthesize.controller_from_json`).

    A file with a ``"sampled"`` block is checked by :func:`fricjax.plainjson.verify_sampled`
    (numpy: the spectral radii, the common ``P`` and the frozen-vertex ``P_k`` by ``eigvalsh``)
    with its binding (:func:`fricjax.plainjson.binding_reasons`: the digest of gains, vertices
    and ``P``, ``sampled.K`` against the gains, the statuses); a continuous certificate (``K``,
    ``P``, ``gamma``, ``vertices``) by :func:`fricjax.plainjson.verify_controller`. A file that
    claims no certificate (a tuned file, a preset) passes. Raises :class:`DataError` in one
    line naming the first reason and the fix."""
    if not _CHECK.get() or not isinstance(d, dict):
        return

    fix = "re-run fricjax synthesize, or pass --no-certificate-check to run it uncertified"
    if isinstance(d.get("sampled"), dict):
        try:
            rep = verify_sampled(d)
        except (ValueError, TypeError, KeyError, np.linalg.LinAlgError) as err:
            rep = {"ok": False, "reasons": [f"unreadable certificate ({err})"]}
        if not rep["ok"]:
            raise DataError(
                message(f"{where}: sampled certificate", "one that holds", rep["reasons"][0], fix)
            )
    elif isinstance(d.get("certificate"), dict) and d["certificate"].get("kind") == "common":
        why = tuned_common_reasons(d)
        if why:
            raise DataError(
                message(f"{where}: common-P certificate", "one that holds", why[0], fix)
            )
    elif all(k in d for k in ("K", "P", "gamma", "vertices")):
        if d.get("controller") is not None:
            rep = verify_controller(d)
            if not rep["ok"]:
                raise DataError(
                    message(f"{where}: LMI certificate", "one that holds", rep["reasons"][0], fix)
                )


def add_certificate_flag(p) -> None:
    """``--no-certificate-check`` (:func:`fricjax.design.sampled_certificate.require_certificate`;
    handled once in :func:`fricjax.app.cli.main`)."""
    p.add_argument(
        "--no-certificate-check",
        action="store_true",
        help="run the controller file even if its certificate does not hold or is not bound "
        "to its gains (says so on stderr)",
    )


def tuned_common_reasons(d: dict, joint=None) -> list:
    """Why the common-P certificate of a tuned file ``d`` (``fricjax tune --certificate
    common``) does not hold (empty when it does): its digest
    (:func:`fricjax.plainjson.tuned_digest`), ``P.common`` positive definite, and, rebuilt from
    the file's gains on ``joint`` (default: the file's ``"plant"`` block with its drive,
    :func:`fricjax.params.plant_joint`, else the built-in joint), every vertex's
    ``(1 - eps) P - A_i' P A_i > 0`` in the stored coordinates
    (:func:`fricjax.design.common_lyapunov.decrease_eigs`)."""

    c = d["certificate"]
    if c.get("digest") != tuned_digest(d):
        return ["certificate.digest does not match the gains and the certificate (edited file)"]
    if c.get("status") != "feasible" or (c.get("P") or {}).get("common") is None:
        return [f"certificate status {c.get('status')!r}: no common P for these gains"]
    try:
        P = np.asarray(c["P"]["common"], float)
        margin = float(c["P"]["margin"])
        T = np.asarray(c["coordinates"]["T"], float)
        s = np.asarray(c["coordinates"]["s"], float)
    except (KeyError, TypeError, ValueError) as err:
        return [f"certificate: unreadable P or coordinates ({err})"]
    if joint is None and isinstance(d.get("plant"), dict):
        try:
            joint = plant_joint(d["plant"])
        except (KeyError, TypeError, ValueError) as err:
            return [f"plant: not a params block with its drive ({err})"]

    g = gains_from_dict(d["controller"])
    vs = build_vertices(
        c["controller"],
        g,
        paper_joint() if joint is None else joint,
        c["box"],
        dt=float(c["dt"]),
        nodes=c["nodes"],
    )
    A = closed_loops(vs, KINDS[c["controller"]].to_K(g))
    if not (T.shape == P.shape == A.shape[1:] and s.shape == P.shape[:1]):
        return [f"certificate: P is {P.shape[0]}x{P.shape[0]}, the rebuilt loop has "
                f"{A.shape[1]} states (another joint or controller)"]  # fmt: skip
    A = (1.0 / s)[:, None] * (T @ A @ np.linalg.inv(T)) * s[None, :]
    ok, mn = check(P, A, margin)
    return [] if ok else [f"(1 - eps) P - A' P A not positive definite (least {mn:.3g})"]
