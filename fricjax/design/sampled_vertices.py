"""The vertices of the sampled polytope: every operating node times every corner of a mismatch
box, each the exact sampled model of :mod:`fricjax.design.sampled_model` (``x+ = A x + B u + Bw w``,
``y = C x``, ``u = K y``), duplicates merged; their closed loops, spectral radii and the balanced
coordinates the synthesis works in (:mod:`fricjax.design.lmi_sampled`).

The open-loop plant part of the vertices is discretized once per (joint, box, nodes, dt) and
cached: a new controller rebuilds only its own rows, batched over the box's corners.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from fricjax.controllers.load_ff import has_load, load_gain, load_of
from fricjax.design.sampled_model import (
    KINDS,
    LOAD,
    SampledModel,
    box_corners,
    box_sides,
    default_box,
    load_positions,
    plant_continuous,
    plant_discrete,
    sampled_model,
    scale_joint,
)
from fricjax.errors import ParameterError, message
from fricjax.fuzzy import PAPER_NODES
from fricjax.plant import total_inertia


class VertexSet(NamedTuple):
    """Stacked vertices in one state space: ``A (m, n, n)``, ``B (m, n, 1)``, ``Bw (m, n, 3)``,
    ``C (m, 2, n)``, ``Cd (m, 1, n)``, ``Dd (m, 1, 1)``, ``Ce (m, 1, n)``; ``node (m,)``,
    ``corner`` (m dicts), ``nominal (m,)`` bool, ``names``."""

    A: np.ndarray
    B: np.ndarray
    Bw: np.ndarray
    C: np.ndarray
    Cd: np.ndarray
    Dd: np.ndarray
    Ce: np.ndarray
    node: np.ndarray
    corner: list
    nominal: np.ndarray
    names: tuple
    dt: float


def _embed(m: SampledModel, names):
    """``m``'s matrices (a single model or a stack, leading axis) in the state space ``names``."""
    ix = np.array([names.index(nm) for nm in m.names])
    n = len(names)
    lead = m.A.shape[:-2]

    def sq(M):
        out = np.zeros(lead + (n, n))
        out[..., ix[:, None], ix[None, :]] = M
        return out

    def rows(M):
        out = np.zeros(M.shape[:-2] + (n, M.shape[-1]))
        out[..., ix, :] = M
        return np.broadcast_to(out, lead + out.shape[-2:])

    def cols(M):
        out = np.zeros(M.shape[:-1] + (n,))
        out[..., ix] = M
        return np.broadcast_to(out, lead + out.shape[-2:])

    Dd = np.broadcast_to(m.Dd, lead + m.Dd.shape[-2:])
    return sq(m.A), rows(m.B), rows(m.Bw), cols(m.C), cols(m.Cd), Dd, cols(m.Ce)


def controller_lti(kind: str, gains, node, dt, dob_order: int = 2, load_gain: float = 0.0):
    """The :class:`fricjax.controllers.registry.ControllerLTI` of ``gains`` at ``node`` [rad/s],
    discrete at ``dt`` [s]: the registry's ``lti`` of ``kind`` (``dob_order`` the Q-filter
    order of an observer kind; ``load_gain`` [N m/rad] the load feed-forward's ``dL_ff/dq`` at
    the linearization's position, passed only where it is not 0)."""
    if kind not in KINDS:
        raise ParameterError(message("kind", f"one of {sorted(KINDS)}", kind, "pass e.g. 'pd'"))
    if load_gain:
        return KINDS[kind].lti(gains, node, dt, dob_order, load_gain=float(load_gain))
    return KINDS[kind].lti(gains, node, dt, dob_order)


def default_nodes(joint, gains=None):
    """The operating nodes: the gains' fuzzy nodes, else the paper's seven."""

    fz = getattr(gains, "fuzzy", None)
    return tuple(float(x) for x in (PAPER_NODES if fz is None else np.asarray(fz.nodes)))


#: The box's discretized plants by (joint, box, nodes, dt, dedupe): the open-loop part of the
#: vertices does not depend on the controller, so a new candidate rebuilds only its own rows.
_PLANTS: dict = {}


def _corners(joint, box: dict) -> list[dict]:
    """The box's corners (:func:`fricjax.design.sampled_model.box_corners`); for a joint with a
    position-dependent load, each at both positions where the load's stiffness is extreme
    (``"load_q"`` [rad], :func:`fricjax.design.sampled_model.load_positions`), the nominal
    corner's first."""
    corners = box_corners(box)
    qs = load_positions(joint.load)
    if not qs:
        return corners
    return [{**c, "load_q": q} for c in corners for q in qs]


def _plant_set(joint, box: dict, nodes, dt: float, dedupe: bool):
    """Per node: ``[(corner indices, Phi (m, p, p), Gamma (m, p, 1), names)]`` grouped by the
    plant's state names (the quasi-static friction may differ between corners), the corners
    whose continuous plant duplicates an earlier one's dropped; and the corners."""
    key = (repr(joint), repr(sorted(box.items())), nodes, float(dt), dedupe)
    hit = _PLANTS.get(key)
    if hit is not None:
        return hit
    corners = _corners(joint, box)
    joints = [scale_joint(joint, {k: x for k, x in c.items() if k != "load_q"}) for c in corners]
    lq = [c.get("load_q") for c in corners]
    per_node = []
    for v in nodes:
        keep, seen = [], set()
        for ci, jc in enumerate(joints):
            Ap, _, nm = plant_continuous(jc, v, dt, load_q=lq[ci])
            if dedupe:
                k = (tuple(nm), np.round(Ap / (np.abs(Ap).max() + 1e-300), 11).tobytes())
                if k in seen:
                    continue
                seen.add(k)
            keep.append(ci)
        groups: dict = {}
        pls = plant_discrete([joints[ci] for ci in keep], v, dt, positions=[lq[ci] for ci in keep])
        for ci, pl in zip(keep, pls):
            groups.setdefault(tuple(pl[2]), []).append((ci, pl))
        per_node.append(
            [
                (
                    np.array([ci for ci, _ in g]),
                    np.stack([pl[0] for _, pl in g]),
                    np.stack([pl[1] for _, pl in g]),
                    list(nm),
                )
                for nm, g in groups.items()
            ]
        )
    if len(_PLANTS) > 64:
        _PLANTS.clear()
    hit = _PLANTS[key] = (per_node, corners)
    return hit


def subset(vs: VertexSet, mask) -> VertexSet:
    """The vertices of ``vs`` where ``mask`` ``(m,)`` holds."""
    idx = np.flatnonzero(mask)
    return vs._replace(
        **{
            f: getattr(vs, f)[idx]
            for f in ("A", "B", "Bw", "C", "Cd", "Dd", "Ce", "node", "nominal")
        },
        corner=[vs.corner[i] for i in idx],
    )


def build_vertices(
    kind: str, gains, joint, box=None, *, dt=1e-3, nodes=None, dedupe: bool = True
) -> VertexSet:
    """Every node times every corner of ``box`` (name -> relative half-width [-]; default
    :func:`fricjax.design.sampled_model.default_box`), duplicates merged; the nominal corners first.
    ``dt`` [s], ``nodes`` ``(n,)`` [rad/s] (default the gains' fuzzy nodes).

    A joint with a position-dependent load ``L(q)`` (:attr:`fricjax.plant.Joint.load`) is
    linearized at both positions where its stiffness ``dL/dq`` is extreme (gravity: ``+-m g l``),
    every corner at each (the box's ``"load"`` scales the load), and the controller with its
    load feed-forward at the measured position linearized there (``load_gain = dL_ff/dq``): the
    vertices hold the residual stiffness ``dL/dq - dL_ff/dq`` over the box, the load's
    identification error that the feed-forward leaves, not only its nominal cancellation.
    Without a load (the box's ``"load"`` then dropped) the vertices are those of before."""
    box = default_box(joint=joint) if box is None else dict(box)
    if not has_load(joint.load):
        box.pop(LOAD, None)
    for k, w in box.items():
        ok = isinstance(w, (int, float)) or (isinstance(w, (list, tuple)) and len(w) == 2)
        d, u = box_sides(w) if ok else (math.nan, math.nan)
        if not (0 <= d < 1 and 0 <= u < math.inf):
            raise ParameterError(
                message(
                    f"box.{k}",
                    "a relative half-width in [0, 1), or [down, up] with down in [0, 1) and "
                    "up >= 0",
                    w,
                    "pass e.g. 0.2",
                )
            )
    nodes = default_nodes(joint, gains) if nodes is None else tuple(float(v) for v in nodes)
    per_node, corners = _plant_set(joint, box, nodes, dt, dedupe)
    ff = load_of(gains)
    models, meta = [], []  # one stacked model per (node, group of state names, load position)
    for k, (v, groups) in enumerate(zip(nodes, per_node)):
        ltis: dict = {}
        for cis, Phi, Gam, nm in groups:
            kl = np.array([load_gain(ff, corners[c].get("load_q", 0.0)) for c in cis])
            for g in dict.fromkeys(kl.tolist()):  # one controller per load gain (0: no load)
                sel = np.flatnonzero(kl == g) if len(set(kl.tolist())) > 1 else slice(None)
                if g not in ltis:
                    ltis[g] = controller_lti(kind, gains, v, dt, load_gain=g)
                models.append(sampled_model(joint, ltis[g], v, dt, plant=(Phi[sel], Gam[sel], nm)))
                meta.append((k, cis[sel]))
    names = []
    for m in models:  # union of the state names, in first-seen order
        for nm in m.names:
            if nm not in names:
                names.append(nm)
    order = [nm for nm in models[0].names] + [nm for nm in names if nm not in models[0].names]
    # keep "z" with the plant states
    if "z" in order and "z" not in models[0].names:
        order.remove("z")
        order.insert(order.index("qd_link") + 1 if "qd_link" in order else 2, "z")
    mats = [_embed(m, order) for m in models]
    # vertices per node in corner order (the nominal corner, index 0, first)
    ci = np.concatenate([c for _, c in meta])
    at = np.concatenate([np.full(len(c), k) for k, c in meta])
    perm = np.lexsort((ci, at))
    node = np.asarray(nodes, float)[at]
    st = [np.concatenate([x[k] for x in mats])[perm] for k in range(7)]
    n_nominal = max(1, len(load_positions(joint.load)))  # the nominal corner at each position
    return VertexSet(
        *st,
        node[perm],
        [corners[i] for i in ci[perm]],
        ci[perm] < n_nominal,
        tuple(order),
        float(dt),
    )


def closed_loops(vs: VertexSet, K) -> np.ndarray:
    """``A + B K C`` of every vertex, ``(m, n, n)`` (``K`` (1, 2) or (batch, 1, 2) -> with a
    leading batch axis)."""
    K = np.asarray(K, float)
    if K.ndim == 3:
        return vs.A[None] + np.einsum("vni,bij,vjm->bvnm", vs.B, K, vs.C)
    return vs.A + vs.B @ K.reshape(1, 2) @ vs.C


def spectral_radii(vs: VertexSet, K) -> np.ndarray:
    """Spectral radius of every closed-loop vertex (``(m,)``, or ``(batch, m)``)."""
    return np.max(np.abs(np.linalg.eigvals(closed_loops(vs, K))), axis=-1)


# --- coordinates ---------------------------------------------------------------------------


def _coordinates(vs: VertexSet):
    """``T (n, n)``: new = T x, the first two rows the outputs ``y`` (the same for every
    vertex), the others error coordinates ``q - q_prev``, ``q - q_link``, ``qd - qd_link``."""
    names = list(vs.names)
    n = len(names)
    C = vs.C[0]
    if not np.allclose(vs.C, C):
        raise ParameterError(
            message("box", "the same sensor at every vertex", "varying C", "do not box sensors")
        )
    E = np.eye(n)
    ix = {nm: k for k, nm in enumerate(names)}
    piv1 = ix["q"]  # y1 = q + n_enc: keep n_enc (not q, its near-copy)
    piv2 = ix["vf_prev"] if "vf_prev" in ix else ix["q_prev"]
    rows = [C[0], C[1]]
    for nm in names:
        k = ix[nm]
        if k in (piv1, piv2):
            continue
        if nm == "q_prev":
            rows.append(E[ix["q"]] - E[k])
        elif nm == "q_link":
            rows.append(E[ix["q"]] - E[k])
        elif nm == "qd_link":
            rows.append(E[ix["qd"]] - E[k])
        else:
            rows.append(E[k])
    T = np.array(rows)
    if np.linalg.cond(T) > 1e12:
        raise ParameterError(
            message("model", "invertible output coordinates", "singular", "report this joint")
        )
    return T


def _scales(At, idx):
    """Diagonal scales that balance the nominal vertices' matrices (LAPACK's balancing, as
    ``scipy.linalg.matrix_balance``, of ``sum_v |A_v|``)."""
    from scipy.linalg import matrix_balance

    M = np.sum(np.abs(At[idx]), axis=0)
    M = M + 1e-12 * np.abs(M).max() * np.eye(M.shape[0])
    _, (s, _) = matrix_balance(M, permute=False, separate=True)
    return np.asarray(s, float)


class Transformed(NamedTuple):
    """The vertices in balanced output/error coordinates ``x_hat = S^-1 T x``: ``A (m, n, n)``,
    ``B (m, n, 1)``, ``Bw (m, n, 3)`` (channels divided by ``cw``), ``Cd``, ``Ce (m, 1, n)``,
    ``Dd (m, 1, 1)``, ``T (n, n)``, ``s (n,)``, ``cw (3,)``."""

    A: np.ndarray
    B: np.ndarray
    Bw: np.ndarray
    Cd: np.ndarray
    Ce: np.ndarray
    Dd: np.ndarray
    T: np.ndarray  # x_hat = S^-1 T x
    s: np.ndarray  # scales
    cw: np.ndarray  # noise channel scales (3,)


def transform(vs: VertexSet) -> Transformed:
    """The vertices ``vs`` (``A (m, n, n)``...) in output/error coordinates, balanced:
    ``x_hat = S^-1 T x``."""
    T = _coordinates(vs)
    Ti = np.linalg.inv(T)
    A1 = T @ vs.A @ Ti
    Bw1 = T @ vs.Bw
    s = _scales(A1, np.flatnonzero(vs.nominal))
    Si = 1.0 / s
    A2 = Si[:, None] * A1 * s[None, :]
    B2 = Si[:, None] * (T @ vs.B)
    Bw2 = Si[:, None] * Bw1
    # each noise channel normalized to O(1) (the H2 bounds scale with it; undone in _solve)
    cw = np.max(np.abs(Bw2[vs.nominal]), axis=(0, 1))
    cw = np.where(cw > 0, cw, 1.0)
    cw[:2] = cw[:2].max()  # the two noises share one gramian: one scale
    Bw2 = Bw2 / cw
    Cd2 = (vs.Cd @ Ti) * s[None, :]
    Ce2 = (vs.Ce @ Ti) * s[None, :]
    return Transformed(A2, B2, Bw2, Cd2, Ce2, vs.Dd, T, s, cw)


def _hat_closed(tv: Transformed, K, idx=None):
    """Closed loops in the balanced coordinates: ``A_hat + B_hat (K s_y) [I 0]``;
    ``K (b, 1, 2)`` -> ``(b, m, n, n)``."""
    A = tv.A if idx is None else tv.A[idx]
    B = tv.B if idx is None else tv.B[idx]
    Ks = np.asarray(K, float).reshape(-1, 1, 2) * tv.s[None, None, :2]
    n = A.shape[-1]
    KC = np.zeros((Ks.shape[0], 1, n))
    KC[:, :, :2] = Ks
    return A[None] + np.einsum("vni,bim->bvnm", B, KC)


def gain_ranges(joint):
    """The search ranges ``(kp_range, kd_range)`` of the feedback gains on ``joint``: the
    closed-loop bandwidths ``kp / J`` in ``[1e2, 1e7]`` 1/s^2 and ``kd / J`` in ``[1, 1e5]``
    1/s for its total inertia ``J`` (on the built-in joint, J = 0.01 kg m^2: kp in [1, 1e5]
    N m/rad, kd in [0.01, 1e3] N m s/rad), so that a 95 kg axis is searched as widely."""

    J = float(total_inertia(joint))
    return (1e2 * J, 1e7 * J), (J, 1e5 * J)


def log_grid(r, points: int) -> np.ndarray:
    """``points`` values log-spaced over the range ``r = (lo, hi)``, ``(points,)``."""
    return np.logspace(math.log10(r[0]), math.log10(r[1]), points)


def gain_grid(kp, kd) -> np.ndarray:
    """Every ``K = (-kp_i, -kd_j)`` of the values ``kp (p,)``, ``kd (q,)``: ``(p q, 1, 2)``, kp
    major."""
    KP, KD = np.meshgrid(kp, kd, indexing="ij")
    return np.stack([-KP.ravel(), -KD.ravel()], axis=1)[:, None, :]


def unstabilizable_nodes(vs, tv=None, kp_range=(1.0, 1e5), kd_range=(1e-2, 1e3), points=25):
    """``{node: least spectral radius}`` of the nominal node models that no ``K = (-kp, -kd)``
    of the log grid stabilizes (on the built-in joint: +-0.01 rad/s, where the Stribeck slope
    with the bristle damping makes the frozen motion locally unstable); the ranges as
    :func:`gain_ranges` of the joint."""
    tv = transform(vs) if tv is None else tv
    Kg = gain_grid(log_grid(kp_range, points), log_grid(kd_range, points))
    nom = np.flatnonzero(vs.nominal)
    rmin = np.max(np.abs(np.linalg.eigvals(_hat_closed(tv, Kg, nom))), axis=-1).min(axis=0)
    return {float(vs.node[v]): float(r) for v, r in zip(nom, rmin) if r >= 1.0}
