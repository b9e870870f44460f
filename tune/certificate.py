"""The tuner's per-candidate certificates: functions ``certify(gains_list) -> [CertStatus]``
with ``restore(x)`` for a start outside the certified set (:mod:`fricjax.tune.optimizer`).

* :class:`SampledCertificate` (the default, every controller kind): the sampled-loop check of
  :func:`fricjax.design.lmi_sampled.certify_sampled`. Every frozen node model of the loop the
  simulator runs (1 kHz zero-order hold, delay, velocity filter, current lag, resonance, the
  controller's own discrete states) at every corner of the mismatch box (default +-20 % on every
  mechanical and friction parameter) has spectral radius below 1. The nodes whose frozen model no
  ``(k_p, k_d)`` stabilizes are left out once, from the start's gains, and named; a check of one
  candidate rebuilds only the controller's rows of the cached open-loop vertices (one batched
  ``eigvals``, ~10 ms on the built-in joint's 517 vertices). It does not certify switching
  between nodes, quantization, saturation or the box's interior (docs/tune.md).
* :class:`LMICertificate` (``--certificate continuous``): the paper's continuous frozen loop
  models with one common ``P`` of the bounded-real LMI at level ``gamma``
  (:class:`Certificate`, :class:`Certifier`, :func:`restore`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
from fricjax.tune.coordinates import Layout, concrete_gains, coordinates_of, unpack

from fricjax.controllers import registry
from fricjax.controllers.fuzzy_observer import ProposedGains
from fricjax.design.common_lyapunov import DEFAULT_MARGIN, common_lyapunov, decrease_holds
from fricjax.design.lmi import FeasibilityChecker, make_vertices, verify
from fricjax.design.lmi_sampled import most_stable_gain, outer_grid, synthesize_best
from fricjax.design.loop_model import loop_rhs, loop_vertices, state_feedback_gain
from fricjax.design.sampled_certificate import _cache_key, balanced_closed_loops, certify_sampled
from fricjax.design.sampled_model import KINDS, default_box, kind_of
from fricjax.design.sampled_vertices import build_vertices, closed_loops, default_nodes
from fricjax.errors import FricjaxTypeError, ParameterError, message


class Certificate(NamedTuple):
    """Settings of the LMI certificate (module docstring): the loop model (``friction`` of
    :func:`fricjax.design.loop_model.loop_vertices`), the mismatch box [N m/rad, N m s/rad], the
    prescribed level ``gamma`` [rad/(N m)], the pole disk [rad/s] (None: none) and the
    controller reading."""

    friction: str = "estimate"
    dsigma0: float = 0.0
    dd0: float = 0.0
    gamma: float = 100.0
    max_pole: float | None = None
    reading: str = "consistent"


class CertStatus(NamedTuple):
    """One candidate's certificate: ``feasible`` (checker found a verified ``P``),
    ``verified`` (independent :func:`fricjax.design.lmi.verify` on vertices rebuilt from the gains),
    the level, the checker's status, the largest LMI eigenvalue and the largest real part of
    the closed-loop vertex eigenvalues [1/s], and a reason."""

    feasible: bool
    verified: bool
    gamma: float
    status: str
    lmi_max_eig: float
    max_real: float
    info: str
    margin: float = math.nan  # > 0 iff certified, when the certificate has a scalar margin


def closed_loop_vertices(gains: ProposedGains, inertia: float, cert: Certificate):
    """Analysis vertices of the candidate: ``A = A_i + B2_i K``, ``B2 = 0``, ``C1 + D2 K``.

    ``inertia``: the nominal joint inertia [kg m^2]; returns :class:`fricjax.design.lmi.Vertices`
    with ``A`` of shape ``(m, 3, 3)`` (m = nodes x box corners).
    """

    V = loop_vertices(
        gains, inertia, cert.dsigma0, cert.dd0, reading=cert.reading, friction=cert.friction
    )
    K = state_feedback_gain(gains, cert.reading)
    return make_vertices(V.A + V.B2 @ K, V.B1, np.zeros_like(V.B2), V.C1 + V.D2 @ K, None, V.D1)


class Certifier:
    """LMI certificates of candidate gains, checked in batches (:meth:`check_many`)."""

    def __init__(self, template: ProposedGains, inertia: float, cert: Certificate):

        if not isinstance(template, ProposedGains):
            raise FricjaxTypeError(
                message(
                    "gains",
                    "ProposedGains (the LMI certifies the proposed controller's loop)",
                    type(template).__name__,
                    "tune PD/DOB without a certificate (certificate=None)",
                )
            )
        if not (math.isfinite(cert.gamma) and cert.gamma > 0):
            raise ParameterError(message("gamma", "a level > 0", cert.gamma, "e.g. 100"))
        self.cert, self.inertia = cert, float(inertia)
        self.checker = FeasibilityChecker(
            closed_loop_vertices(template, inertia, cert),
            gamma=cert.gamma,
            max_pole=cert.max_pole,
        )
        self.n_checks = 0

    def check_many(self, gains_list) -> list[CertStatus]:
        """The certificate of each gain set (one LMI solve each, run together)."""

        Vs = [closed_loop_vertices(g, self.inertia, self.cert) for g in gains_list]
        self.n_checks += len(Vs)
        results = self.checker.check_many(Vs)
        out = []
        for g, V, r in zip(gains_list, Vs, results):
            max_real = float(np.max(np.linalg.eigvals(V.A).real))
            feasible = bool(r.verified and r.status in ("feasible", "optimal"))
            ok, lmax, info = False, math.nan, r.info or r.status
            if feasible:
                # independent re-check on vertices rebuilt from the concrete gains
                rep = verify(r, closed_loop_vertices(g, self.inertia, self.cert), margin=0.0)
                ok, lmax = bool(rep.ok), float(np.max(rep.lmi_max_eig))
                info = "; ".join(rep.reasons) or "verified"
            out.append(
                CertStatus(feasible, ok, float(self.cert.gamma), r.status, lmax, max_real, info)
            )
        return out


def restore(
    certifier: Certifier,
    start,
    lay: Layout,
    x0,
    *,
    steps: int = 300,
    lr: float = 0.02,
):
    """Move ``x0`` (infeasible) to a nearby certified point, or return None with the reason.

    Gradient descent (Adam) on ``phi(x) = sum_vertices softplus(s (max Re eig(A_cl) + m)) / s``
    from ``x0``, the margin ``m`` doubling while the vertices are all stable but the LMI (one
    common P) is still infeasible; the LMI is checked at every iterate and the first certified
    one is returned: the nearest feasible point *found along this path* (not a projection).
    Returns ``(x, n_steps, cert, reason)``.
    """

    cert = certifier.cert
    inertia = certifier.inertia
    nodes = np.asarray(start.fuzzy.nodes)

    def acl(x):

        g = unpack(start, lay, x)
        mats = []
        for v_i in nodes:
            for ds in (-cert.dsigma0, cert.dsigma0):
                for dd in (-cert.dd0, cert.dd0):
                    f = lambda s, v_i=v_i, ds=ds, dd=dd: loop_rhs(  # noqa: E731
                        s, g, inertia, v_i, ds, dd, cert.reading, friction=cert.friction
                    )
                    mats.append(jax.jacfwd(f)(jnp.zeros(3)))
        return jnp.stack(mats)

    def phi(x, m):
        ev = jnp.linalg.eigvals(acl(x)).real.max(axis=1)
        s = 0.1
        return jnp.sum(jax.nn.softplus(s * (ev + m)) / s)

    grad = jax.jit(jax.grad(phi))
    max_real = jax.jit(lambda x: jnp.max(jnp.linalg.eigvals(acl(x)).real))
    x = jnp.asarray(x0, float)
    opt = optax.adam(lr)
    st = opt.init(x)
    m = 1.0
    for k in range(steps):
        c = certifier.check_many([concrete_gains(start, lay, x)])[0]
        if c.feasible and c.verified:
            return np.asarray(x), k, c, "certified"
        ev = float(max_real(x))
        if ev < -m:
            m *= 2.0  # all vertices stable with margin m but no common P: ask for more
        g = grad(x, m)
        if not bool(jnp.all(jnp.isfinite(g))):
            return None, k, c, "restoration gradient is not finite"
        u, st = opt.update(g, st)
        x = x + u
    return None, steps, c, f"no certified point within {steps} restoration steps"


class LMICertificate:
    """Today's default certificate as a function: ``certify(gains_list) -> [CertStatus]``
    (:class:`Certifier`), with ``restore(x)`` (:func:`restore`) for an infeasible start and the
    level ``gamma``. Any callable from a list of candidate gains to an ok mask, ``(ok,
    margin)`` or a list of :class:`CertStatus` can replace it (docs/tune.md)."""

    def __init__(self, template, inertia: float, cert: Certificate, lay: Layout | None = None):
        self.certifier = Certifier(template, inertia, cert)
        self.template, self.lay, self.gamma = template, lay, float(cert.gamma)
        self.describe = {"kind": "lmi", **cert._asdict()}

    def __call__(self, gains_list):
        return self.certifier.check_many(list(gains_list))

    def restore(self, x):
        return restore(self.certifier, self.template, self.lay, x)


class SampledCertificate:
    """The sampled-loop certificate as a tuner function (module docstring):
    ``certify(gains_list) -> [CertStatus]`` with ``margin = 1 - max spectral radius`` and
    ``max_real = ln(max spectral radius) / dt`` [1/s] (the continuous-time equivalent);
    ``restore(x)`` moves a start outside the certified set by re-synthesizing its feedback gains
    (:meth:`restore`).

    ``template`` the start's gains (any kind of :data:`fricjax.design.sampled_model.KINDS`),
    ``joint``
    the nominal joint, ``box`` name -> relative half-width (default +-20 % on every parameter of
    the sampled model the joint has), ``dt`` [s], ``lay`` the tuned coordinates (for
    ``restore``), ``chatter_bound`` [N m] the restoration's synthesis bound,
    ``operating_nodes`` the nodes [rad/s] certified (default
    :func:`fricjax.design.sampled_vertices.default_nodes`; on an identified joint its identified
    nodes), less those no gain stabilizes.
    """

    #: Whether :meth:`restore`'s synthesis requires one common Lyapunov matrix.
    common_synthesis = False

    def __init__(
        self,
        template,
        joint,
        box=None,
        *,
        dt=1e-3,
        lay=None,
        chatter_bound=None,
        operating_nodes=None,
    ):

        self.kind = kind_of(template)
        self.template, self.joint, self.lay, self.dt = template, joint, lay, float(dt)
        self.box = default_box(joint=joint) if box is None else dict(box)
        self.chatter_bound = chatter_bound
        on = default_nodes(joint, template) if operating_nodes is None else operating_nodes
        self.operating = tuple(float(v) for v in on)
        first = certify_sampled(self.kind, template, joint, self.box, dt=dt, nodes=self.operating)
        self.excluded = dict(first.excluded_nodes)
        self.nodes = [v for v in self.operating if v not in self.excluded]
        if not self.nodes:
            raise ParameterError(
                message(
                    "certificate",
                    "a node whose frozen sampled loop some (k_p, k_d) stabilizes",
                    f"none of {len(self.excluded)} nodes",
                    "tune without a certificate (--certificate none) or on another joint",
                )
            )
        self.describe = {
            "kind": "sampled",
            "controller": self.kind,
            "dt": self.dt,
            "box": self.box,
            "nodes": list(self.operating),
            "excluded_nodes": sorted(self.excluded),
        }

    def __call__(self, gains_list) -> list:

        gl = list(gains_list)
        out = [None] * len(gl)
        groups: dict = {}  # candidates that differ only in K: one eigenvalue call
        for i, g in enumerate(gl):
            groups.setdefault(repr(_cache_key(self.kind, g, None, None, 0)), []).append(i)
        for idx in groups.values():
            r = certify_sampled(
                self.kind,
                [gl[i] for i in idx],
                self.joint,
                self.box,
                dt=self.dt,
                exclude=self.excluded,
                nodes=self.operating,
            )
            for i, ok, m, rho in zip(idx, r.ok, r.margin, r.rho):
                rmax = float(np.max(rho))
                out[i] = CertStatus(
                    bool(ok),
                    bool(ok),
                    math.nan,
                    "stable" if ok else "unstable",
                    math.nan,
                    math.log(rmax) / self.dt if rmax > 0 else -math.inf,
                    f"spectral radius {rmax:.6f} at {len(rho)} vertices"
                    + ("" if ok else f", > 1 at {int(np.sum(rho >= 1))}"),
                    float(m),
                )
        return out

    def leave_out(self, nodes) -> None:
        """Leave ``nodes`` out of the certificate from now on: those the start's restoration
        left out (no gain stabilizes each together with the other nodes, as ``synthesize``
        leaves them out; called before the search, so every iterate is held to one set)."""
        extra = [float(v) for v in nodes if float(v) in self.nodes]
        if extra and len(extra) < len(self.nodes):
            self.excluded.update({v: math.nan for v in extra})
            self.nodes = [v for v in self.nodes if v not in extra]
            self.describe["excluded_nodes"] = sorted(self.excluded)

    def restore(self, x):
        """``(X, steps, status, reason)``: certified points ``X (k, P)`` (the search starts
        from the one of least cost), or ``(None, ...)`` with the reason: ``x`` with its feedback
        gains re-synthesized on the certificate's vertices. The synthesis
        (:func:`fricjax.design.lmi_sampled.synthesize_best`) holds every other gain but ``k_z`` /
        the DOB cut-off when those are tuned (its outer grid) and leaves out the nodes no gain
        stabilizes together with the others, which the certificate then leaves out too
        (:meth:`leave_out`, as ``synthesize`` does); if no ``K`` meets the chatter bound
        (the objective's penalty, not the certificate), the most stable certified ``K``
        (:func:`fricjax.design.lmi_sampled.most_stable_gain`) is the start instead. ``X`` holds the
        best synthesis first, then every other certified one of the outer grid (``status`` is the
        first's)."""

        g = concrete_gains(self.template, self.lay, x)
        kind = registry.get(self.kind)
        names = kind.feedback
        tuned = {p.field for p in self.lay.params}
        if not set(names) <= tuned:
            st = self([g])[0]
            return None, 0, st, f"the feedback gains {names} are not tuned, so none can move"
        outer = kind.outer[0] if kind.outer else None
        cands = outer_grid(self.kind, g) if outer in tuned else [g]
        kw = dict(dt=self.dt, nodes=self.nodes)
        best, results = synthesize_best(
            self.kind,
            g,
            self.joint,
            self.box,
            candidates=cands,
            chatter_bound=self.chatter_bound,
            common=self.common_synthesis,
            **kw,
        )
        fixed, why = best.gains, best.binding
        self.leave_out(best.info.get("unstabilizable_nodes", {}) if fixed is not None else {})
        if fixed is None:
            found = [(most_stable_gain(self.kind, c, self.joint, self.box, **kw), c) for c in cands]
            found = [(m, K, c) for (K, m), c in found if K is not None]
            if found:
                _, K, c = max(found, key=lambda f: f[0])
                fixed = KINDS[self.kind].from_K(c, K)
        if fixed is None:
            st = self([g])[0]
            return None, len(cands), st, f"no certified {names} ({best.status}: {why})"
        xr = coordinates_of(fixed, self.template, self.lay)
        st = self([concrete_gains(self.template, self.lay, xr)])[0]
        if not st.feasible:
            return None, len(cands), st, "restored not certified"
        # every certified synthesis of the outer grid: the search measures them and starts
        # from the best (the synthesis optimizes a disturbance H2, not the task)
        rows = [xr] + [
            coordinates_of(r.gains, self.template, self.lay)
            for r in results
            if r.gains is not None and r is not best
        ]
        return np.stack(rows), len(cands), st, "certified"


class CommonCertificate(SampledCertificate):
    """The common-P certificate as a tuner function (``--certificate common``): a candidate
    passes when its frozen vertices are stable (:class:`SampledCertificate`, one batched
    ``eigvals``) and one Lyapunov matrix ``P`` satisfies ``A_i' P A_i - (1 - eps) P < 0`` at
    every vertex of the same polytope (:mod:`fricjax.design.common_lyapunov`: every blend and
    switching sequence of the nodes, every plant in the corners' hull; not quantization or
    saturation).

    Fast path: the last accepted ``P`` is kept and a candidate is checked against it by one
    batched Cholesky factorization of ``(1 - eps) P - A_i' P A_i`` less its rounding floor
    (:func:`fricjax.design.common_lyapunov.decrease_holds`; no solve); the SDP (cvxpy + Clarabel,
    which has no warm start: the kept ``P`` is the warm start) is solved only when that fails.
    The vertices are expressed in the start's coordinates (``T``, ``s`` fixed at
    construction), so a kept ``P`` stays meaningful when the controller's own gains move.
    ``n_fast`` / ``n_solves`` count both; each status says which decided it (``"common P (fast
    check)"``, ``"common P (SDP solve)"``, ``"no common P"``, ``"unstable vertex"``), and the
    history records it; a status's ``margin`` is the frozen one (``1 - max spectral radius``)
    when the common ``P`` holds, negative when it does not. ``margin`` the decay margin
    ``eps``; ``nodes`` the operating nodes [rad/s] (default the start's fuzzy nodes less those
    no gain stabilizes); other arguments as :class:`SampledCertificate`."""

    common_synthesis = True  # restore: the gain search under the common-P constraint

    def __init__(self, template, joint, box=None, *, margin=None, nodes=None, **kw):

        super().__init__(template, joint, box, **kw)
        if nodes is not None:  # a node set of its own (e.g. a common_next_best's)
            self.nodes = [float(v) for v in nodes]
            self.excluded = {v: math.nan for v in self.operating if v not in self.nodes}
            self.describe["excluded_nodes"] = sorted(self.excluded)
        self.margin = DEFAULT_MARGIN if margin is None else float(margin)
        self._vs: dict = {}
        vs = self._vertices(template)

        A, self.T, self.s = balanced_closed_loops(vs, KINDS[self.kind].to_K(template))
        self.Ti = np.linalg.inv(self.T)
        r = common_lyapunov(A, self.margin)
        self.P = r.P
        self.n_fast, self.n_solves = 0, 1
        self.solve_seconds = [r.seconds]
        self.describe = {
            **self.describe,
            "kind": "common",
            "margin": self.margin,
            "start_common_status": r.status,
        }

    def leave_out(self, nodes) -> None:
        """As :meth:`SampledCertificate.leave_out`; the vertices are rebuilt on the kept nodes
        (the kept ``P`` holds on any subset of its vertices)."""
        super().leave_out(nodes)
        self._vs.clear()

    def _vertices(self, g):

        key = repr(_cache_key(self.kind, g, None, None, 0))
        vs = self._vs.get(key)
        if vs is None:
            if len(self._vs) > 16:
                self._vs.clear()
            vs = self._vs[key] = build_vertices(
                self.kind, g, self.joint, self.box, dt=self.dt, nodes=self.nodes
            )
        return vs

    def closed_loops(self, g) -> np.ndarray:
        """The candidate's closed-loop vertices ``(m, n, n)`` in the start's coordinates."""

        A = closed_loops(self._vertices(g), KINDS[self.kind].to_K(g))
        return (1.0 / self.s)[:, None] * (self.T @ A @ self.Ti) * self.s[None, :]

    def __call__(self, gains_list) -> list:

        gl = list(gains_list)
        frozen = super().__call__(gl)
        out = []
        for g, st in zip(gl, frozen):
            if not st.feasible:
                out.append(st._replace(status="unstable vertex"))
                continue
            A = self.closed_loops(g)
            if self.P is not None:
                self.n_fast += 1
                if decrease_holds(self.P, A, self.margin):
                    # the margin the search slides on: the frozen one (> 0 here)
                    out.append(st._replace(status="common P (fast check)"))
                    continue
            r = common_lyapunov(A, self.margin)
            self.n_solves += 1
            self.solve_seconds.append(r.seconds)
            if r.status == "feasible":
                self.P = r.P
                out.append(st._replace(status="common P (SDP solve)"))
            else:
                m = -1e-12
                out.append(
                    CertStatus(
                        False,
                        False,
                        math.nan,
                        "no common P",
                        math.nan,
                        st.max_real,
                        f"no common P ({r.status}) over {len(A)} vertices",
                        min(m, -1e-12),
                    )
                )
        return out

    def counts(self) -> dict:
        """``{"fast_checks", "sdp_solves", "sdp_seconds"}`` so far."""
        return {
            "fast_checks": self.n_fast,
            "sdp_solves": self.n_solves,
            "sdp_seconds": float(np.sum(self.solve_seconds)),
        }
