"""Why a sampled synthesis has no answer: the nodes to leave out, and why, in words.

When no gain ``K = (-kp, -kd)`` of the search grid is stable at every vertex of the sampled
polytope (:mod:`fricjax.design.sampled_vertices`), the exact search
(:func:`fricjax.design.lmi_sampled.synthesize_search`) asks this module which nodes conflict with
the others (:func:`conflicting_nodes` on the nominal models, :func:`corner_conflicts` at the box
corners) and names each with the slowest mode of its loop and the states in it
(:func:`node_reason`: e.g. the friction observer's integrator at ``v = 0``), the words
docs/lmi.md explains. Exact evaluation (batched eigenvalues), no LMI.
"""

from __future__ import annotations

import math

import numpy as np

from fricjax.design.sampled_vertices import _hat_closed, closed_loops, gain_grid, log_grid, subset


def _nominal_radii(vs, tv, kp_range, kd_range, points):
    """``(Kg (k, 1, 2), nom (m,), rho (k, m))``: the log grid of gains and the spectral radius
    of every nominal node model under each."""
    Kg = gain_grid(log_grid(kp_range, points), log_grid(kd_range, points))
    nom = np.flatnonzero(vs.nominal)
    rho = np.max(np.abs(np.linalg.eigvals(_hat_closed(tv, Kg, nom))), axis=-1)
    return Kg, nom, rho


def conflicting_nodes(vs, tv, kp_range, kd_range, points=25, skip=()):
    """``{node: least spectral radius}`` of the nominal nodes (not in ``skip``) left unstable
    by the gain of the grid that stabilizes the most of them (ties: the least largest radius
    over those it stabilizes), when no gain stabilizes them all: each such node is stable for
    some gains, but only for gains the others cannot take (on a light joint with an undamped
    presliding spring: v = 0 only for the least ``kd``, the moving nodes only for more).
    ``vs`` the :class:`VertexSet` (``m`` vertices), ``tv`` its :class:`Transformed`; ``kp_range``
    [N m/rad], ``kd_range`` [N m s/rad]; nodes [rad/s]."""
    Kg, nom, rho = _nominal_radii(vs, tv, kp_range, kd_range, points)
    keep = np.array([float(vs.node[v]) not in skip for v in nom])
    if not keep.any():
        return {}
    r = rho[:, keep]
    st = r < 1.0
    if st.all(axis=1).any():
        return {}
    count = st.sum(axis=1)
    worst = np.where(st, r, 0.0).max(axis=1)
    best = np.lexsort((worst, -count))[0]
    ix = nom[keep]
    return {float(vs.node[v]): float(r[:, k].min()) for k, v in enumerate(ix) if not st[best, k]}


#: Engineer's words for the states of the sampled loop (:mod:`fricjax.design.sampled_model`).
_STATE_WORDS = {
    "q": "the position",
    "qd": "the velocity",
    "z": "the friction's presliding (bristle) spring",
    "q_link": "the gear spring",
    "qd_link": "the gear spring",
    "tau_m": "the current loop",
    "tau_prev": "the one-sample delay",
    "q_prev": "the velocity estimate",
    "vf_prev": "the velocity filter",
    "n_enc": "the encoder noise",
    "c:z_hat": "the friction observer's integrator",
    "c:vlp": "the observer's velocity low-pass",
    "c:tau1": "the observer's torque memory",
    "c:tau2": "the observer's torque memory",
}


def _mode_words(vs, v: int, K) -> str:
    """The slowest mode of vertex ``v``'s closed loop under ``K (1, 2)``: "a mode at f Hz (or a
    real mode) of spectral radius r in <states>" (the states of largest participation factors
    ``|v_i w_i|``, right and left eigenvectors, natural coordinates, in words)."""
    A = closed_loops(subset(vs, np.arange(len(vs.node)) == v), K)[0]
    lam, R = np.linalg.eig(A)
    L = np.linalg.inv(R)
    j = int(np.argmax(np.abs(lam)))
    part = np.abs(R[:, j] * L[j, :])
    part = part / max(part.sum(), 1e-300)
    words = []
    for s in np.argsort(-part)[:3]:
        nm = vs.names[s]
        w = _STATE_WORDS.get(nm, "the DOB's disturbance filter" if nm.startswith("c:y") else nm)
        if part[s] > 0.1 and w not in words:
            words.append(w)
    f = abs(float(np.angle(lam[j]))) / (2 * math.pi * vs.dt)
    mode = "a real mode" if f < 1e-9 else f"a mode at {f:.3g} Hz"
    return f"{mode} of spectral radius {abs(lam[j]):.5f} in {' and '.join(words) or 'the loop'}"


def node_reason(vs, tv, node, kp_range, kd_range, points=25) -> str:
    """Why the nominal model at ``node`` [rad/s] is left out, in words: whether any gain of
    the grid stabilizes it alone; its unstable (or slowest) mode under the gain that is most
    stable there (:func:`_mode_words`: frequency [Hz], spectral radius, the states in it)."""
    Kg, nom, rho = _nominal_radii(vs, tv, kp_range, kd_range, points)
    k = [i for i, v in enumerate(nom) if float(vs.node[v]) == float(node)][0]
    i = int(np.argmin(rho[:, k]))
    alone = (
        "no gain in the search range stabilizes its frozen model"
        if rho[:, k].min() >= 1.0
        else "its frozen model is stable only for gains that leave another node unstable"
    )
    kp, kd = -Kg[i, 0, 0], -Kg[i, 0, 1]
    return (
        f"v = {float(node):g}: {alone}; at its most stable gain (kp {kp:.3g}, kd {kd:.3g}) "
        f"{_mode_words(vs, int(nom[k]), Kg[i])}"
    )


def corner_conflicts(vs, tv, kp_range, kd_range, points=25, chunk=25) -> dict:
    """``{node: (least largest corner radius, reason)}`` of the nodes to leave out when no gain
    of the grid is stable at every vertex: the gain that keeps the most nodes stable at all
    their box corners (ties: the least largest radius over those) leaves the others unstable;
    each is named with its worst corner and the slowest mode there under the gain most stable
    at its corners. Empty if one gain is stable everywhere. ``vs`` the :class:`VertexSet`
    (``m`` vertices), ``tv`` its :class:`Transformed`; ``kp_range`` [N m/rad], ``kd_range``
    [N m s/rad]; ``chunk`` gains per eigenvalue call ``(chunk, m, n, n)``."""
    Kg = gain_grid(log_grid(kp_range, points), log_grid(kd_range, points))
    nodes = sorted(set(vs.node.tolist()))
    worst = np.empty((len(Kg), len(nodes)))
    for i in range(0, len(Kg), chunk):  # (chunk, m) radii, reduced per node
        rho = np.max(np.abs(np.linalg.eigvals(_hat_closed(tv, Kg[i : i + chunk]))), axis=-1)
        for j, v in enumerate(nodes):
            worst[i : i + chunk, j] = rho[:, vs.node == v].max(axis=1)
    st = worst < 1.0
    if st.all(axis=1).any():
        return {}
    best = np.lexsort((np.where(st, worst, 0.0).max(axis=1), -st.sum(axis=1)))[0]
    out = {}
    for j, v in enumerate(nodes):
        if st[best, j]:
            continue
        i = int(np.argmin(worst[:, j]))
        idx = np.flatnonzero(vs.node == v)
        rho = np.max(np.abs(np.linalg.eigvals(_hat_closed(tv, Kg[i], idx)[0])), axis=-1)
        c = int(idx[int(np.argmax(rho))])
        corner = ", ".join(f"{k} x{f:g}" for k, f in vs.corner[c].items() if f != 1.0)
        alone = (
            "no gain in the search range keeps all its box corners stable"
            if worst[:, j].min() >= 1.0
            else "its box corners are stable only for gains that leave another node unstable"
        )
        out[float(v)] = (
            float(worst[:, j].min()),
            (
                f"v = {float(v):g}: {alone}; at its most stable gain (kp {-Kg[i, 0, 0]:.3g}, kd "
                f"{-Kg[i, 0, 1]:.3g}) the corner ({corner or 'nominal'}) has "
                f"{_mode_words(vs, c, Kg[i])}"
            ),
        )
    return out
