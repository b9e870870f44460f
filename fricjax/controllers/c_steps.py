"""Each controller kind's step as C99 (the ``c_step`` of its
:class:`fricjax.controllers.registry.Kind`), written operation for operation as the JAX step
of :mod:`fricjax.controllers` computes it, so the C step equals the JAX step to rounding
(``tests/test_export_c.py``). :mod:`fricjax.export_c`
wraps a :class:`fricjax.controllers.registry.CKind` into the three files.

Every function is ``(gains, order=2, reading="consistent") -> CKind`` (a kind ignores what it
does not use).
"""

from __future__ import annotations

import math

import numpy as np

from fricjax.controllers.fuzzy_observer import READINGS
from fricjax.controllers.registry import CKind
from fricjax.fuzzy import Gaussian

__all__ = ["pd_c", "dob_c", "proposed_c", "fuzzy_ff_c"]

#: ``-kp e - kd e_dot + (J_ff qdd_ref + f_ff qd_ref)`` (``fricjax.controllers.pd_control``).
_PD_TORQUE = (
    "(-KP * e - KD * (o->qd - o->qd_ref) + (FF_INERTIA * o->qdd_ref + FF_VISCOUS * o->qd_ref))"
)


def _load_c(g) -> tuple[tuple, str, str]:
    """The load feed-forward ``L_ff(q_meas)`` of :mod:`fricjax.controllers.load_ff` (as
    :func:`fricjax.plant.load_torque` sums it): ``(constants, statements computing ld, " + ld")``;
    nothing where the gains have no load (the step is then the step without it)."""
    load = g.ff_load
    n = len(load.sin)
    if n == 0:
        return (), "", ""
    consts = (("LOAD_SIN", np.asarray(load.sin, float)), ("LOAD_COS", np.asarray(load.cos, float)))
    code = f"""\
    double ld = 0.0 * o->q;
    for (int h = 0; h < {n}; ++h)
        ld = ld + LOAD_SIN[h] * sin((double)(h + 1) * o->q)
            + LOAD_COS[h] * cos((double)(h + 1) * o->q);
"""
    return consts, code, " + ld"


def pd_c(g, order: int = 2, reading: str = "consistent") -> CKind:
    """``tau = -kp e - kd e_dot + J_n qdd_ref + f_v qd_ref + L_ff(q)``
    (:func:`fricjax.controllers.pd`)."""
    lconsts, lcode, plus = _load_c(g)
    consts = (
        ("KP", g.kp),
        ("KD", g.kd),
        ("FF_INERTIA", g.ff_inertia),
        ("FF_VISCOUS", g.ff_viscous),
        *lconsts,
    )
    step = (
        f"    (void)s;\n    const double e = o->q - o->q_ref;\n{lcode}"
        f"    return {_PD_TORQUE}{plus};\n"
    )
    return CKind("pd", (), consts, "    (void)s;\n    (void)o;\n", step)


def _observer_c(n: int, residual: bool, reference: bool = False) -> tuple[str, str]:
    """The Q-filter stages of a DOB of order ``n`` (:func:`fricjax.controllers.dob`): the state
    update and the estimate ``d_hat``. ``residual``: the observer of :func:`fuzzy_ff`, which
    pairs the motion with the command less its feed-forward friction and has no viscous term;
    ``reference``: the DOB's ``observer_ff = 1``, which subtracts the nominal model on the
    reference of the command used (``s->r1``, ``s->r2``) and no measured term."""
    tau = "(DELAY > 0.5 ? s->tau2 : s->tau1)"
    if residual:
        used = f"const double x1 = ({tau} - (DELAY > 0.5 ? s->f2 : s->f1)) - J_WC * (v - s->vlp);"
    elif reference:
        used = f"const double x1 = {tau} - (DELAY > 0.5 ? s->r2 : s->r1);"
    else:
        used = f"const double x1 = ({tau} - FV * v) - J_WC * (v - s->vlp);"
    update = f"""\
    const double b = exp(-WC * o->dt);
    const double v = o->qd;
    const double d_hat = s->y[{n - 1}];
    {used}
    for (i = {n - 1}; i > 0; --i) s->y[i] = b * s->y[i] + (1.0 - b) * s->y[i - 1];
    s->y[0] = b * s->y[0] + (1.0 - b) * x1;
    s->vlp = b * s->vlp + (1.0 - b) * v;
"""
    init = f"""\
    int i;
    for (i = 0; i < {n}; ++i) s->y[i] = 0.0;
    s->vlp = o->qd;
    s->tau1 = 0.0;
    s->tau2 = 0.0;
"""
    return update, init


def dob_c(g, order: int = 2, reading: str = "consistent") -> CKind:
    """The DOB of :func:`fricjax.controllers.dob` with a Q-filter of ``order``."""
    n = int(order)
    wc = 2.0 * math.pi * float(g.cutoff)
    consts = (
        ("KP", g.kp),
        ("KD", g.kd),
        ("FV", g.fv),
        ("WC", wc),
        ("J_WC", float(g.inertia) * wc),
        ("FF_INERTIA", g.ff_inertia),
        ("FF_VISCOUS", g.ff_viscous),
        ("DELAY", g.delay),
    )
    ref = float(g.observer_ff) > 0.5
    if ref:  # no measured term: J_N for the reference's model instead of J_WC
        consts = tuple(c for c in consts if c[0] != "J_WC") + (("J_N", g.inertia),)
    lconsts, lcode, plus = _load_c(g)
    consts += lconsts
    state = (f"double y[{n}];", "double vlp;", "double tau1;", "double tau2;")
    state += ("double r1;", "double r2;") if ref else ()
    update, init = _observer_c(n, residual=False, reference=ref)
    init += "    s->r1 = 0.0;\n    s->r2 = 0.0;\n" if ref else ""
    keep = "    s->r2 = s->r1;\n    s->r1 = J_N * o->qdd_ref + FV * o->qd_ref;\n" if ref else ""
    step = f"""\
    int i;
    const double e = o->q - o->q_ref;
    double tau;
{update}    tau = {_PD_TORQUE}
        + d_hat;
    s->tau2 = s->tau1;
    s->tau1 = tau;
{keep}{lcode}    return tau{plus};
"""
    name = f"dob(order={n}, observer_ff=reference)" if ref else f"dob(order={n})"
    return CKind(name, state, consts, init, step)


def _memberships_c(fz) -> tuple[list, str]:
    """Constants and C helpers of the normalized memberships ``mu_i(v)`` of ``fz``
    (:func:`fricjax.fuzzy.memberships`: one node, Gaussian or triangular), the blend
    ``sum_i mu_i w_i`` and ``signed_phi1`` (``(exp(x) - 1) / x``)."""

    nodes = np.asarray(fz.nodes, float)
    n = nodes.size
    consts = [("NODE_COUNT", n)]
    if n == 1:
        mu = "    mu[0] = 1.0;\n    (void)v;\n"
    elif isinstance(fz.membership, Gaussian):
        gaps = np.diff(nodes)
        spacing = np.concatenate([gaps[:1], (gaps[1:] + gaps[:-1]) / 2, gaps[-1:]])
        consts += [("NODES", nodes), ("WIDTH", float(fz.membership.width) * spacing)]
        mu = f"""\
    int i;
    double m = -HUGE_VAL, sum = 0.0;
    for (i = 0; i < {n}; ++i) {{
        const double r = (v - NODES[i]) / WIDTH[i];
        mu[i] = -0.5 * (r * r);
        if (mu[i] > m) m = mu[i];
    }}
    for (i = 0; i < {n}; ++i) {{
        mu[i] = exp(mu[i] - m);
        sum += mu[i];
    }}
    for (i = 0; i < {n}; ++i) mu[i] = mu[i] / sum;
"""
    else:
        left = np.concatenate([nodes[:1] - 1.0, nodes[:-1]])
        right = np.concatenate([nodes[1:], nodes[-1:] + 1.0])
        consts += [
            ("LEFT", left),
            ("RIGHT", right),
            ("RISE_DEN", nodes - left),
            ("FALL_DEN", right - nodes),
        ]
        mu = f"""\
    int i;
    for (i = 0; i < {n}; ++i) {{
        const double rise = i == 0 ? 1.0 : (v - LEFT[i]) / RISE_DEN[i];
        const double fall = i == {n - 1} ? 1.0 : (RIGHT[i] - v) / FALL_DEN[i];
        double x = rise < fall ? rise : fall;
        if (x < 0.0) x = 0.0;
        if (x > 1.0) x = 1.0;
        mu[i] = x;
    }}
"""
    helpers = f"""\
/* Normalized memberships mu_i(v) of the {n} nodes (fricjax.fuzzy.memberships). */
static void memberships(double v, double mu[{n}])
{{
{mu}}}

/* sum_i mu_i w_i */
static double blend(const double mu[{n}], const double w[{n}])
{{
    int i;
    double acc = 0.0;
    for (i = 0; i < {n}; ++i) acc += mu[i] * w[i];
    return acc;
}}

/* (exp(x) - 1) / x, series near 0 (fricjax.controllers.fuzzy_observer._signed_phi1) */
static double signed_phi1(double x)
{{
    if (fabs(x) < 1e-6) return 1.0 + x / 2.0 + x * x / 6.0;
    return expm1(x) / x;
}}
"""
    return consts, helpers


_PROPOSED_STEP = """\
    double mu[NODE_COUNT];
    const double e = o->q - o->q_ref;
    const double e_dot = o->qd - o->qd_ref;
    const double v = o->qd;
    const double z = s->z_hat;
    double alpha, l, kap, kapp, pd_part, tau_star, a, b, friction_hat, f_hat, tau;
    memberships(v, mu);
    alpha = blend(mu, ALPHA);
    l = blend(mu, L);
    kap = blend(mu, KAPPA);
    kapp = blend(mu, KAPPA_PRIME);
    pd_part = -(K_P * e + K_D * e_dot);
    tau_star = pd_part + S_Z_K_Z * z;
    a = alpha + S_L * l * S_Z * K_Z;
    b = S_K * kap * e + v + S_L * l * pd_part;
    friction_hat = SIGMA0 * z + D0 * v;
    f_hat = LAM * tau_star + S_K * kapp * e + friction_hat;
    tau = LAM * tau_star + f_hat;
    s->z_hat = z + (a * z + b) * o->dt * signed_phi1(a * o->dt);
"""


def proposed_c(g, order: int = 2, reading: str = "consistent") -> CKind:
    """The fuzzy observer of :func:`fricjax.controllers.proposed` (any nodes, triangular or
    Gaussian memberships, any reading)."""

    rd = READINGS[reading]
    fz = g.fuzzy
    mconsts, helpers = _memberships_c(fz)
    consts = [
        mconsts[0],
        ("K_P", g.k_p),
        ("K_D", g.k_d),
        ("S_Z_K_Z", rd.s_z * float(g.k_z)),
        ("LAM", g.lam),
        ("SIGMA0", fz.sigma0),
        ("D0", fz.d0),
        ("FF_INERTIA", g.ff_inertia),
        ("S_Z", rd.s_z),
        ("S_L", rd.s_l),
        ("S_K", rd.s_k),
        ("K_Z", g.k_z),
        ("ALPHA", np.asarray(fz.alpha, float)),
        ("L", np.asarray(g.l, float)),
        ("KAPPA", np.asarray(g.kappa, float)),
        ("KAPPA_PRIME", np.asarray(g.kappa_prime, float)),
        *mconsts[1:],
    ]
    lconsts, lcode, plus = _load_c(g)
    consts += lconsts
    n = int(np.size(fz.nodes))
    init = "    (void)o;\n    s->z_hat = 0.0;\n"
    kind = f"proposed(reading={reading!r}, nodes={n})"
    step = (
        _PROPOSED_STEP
        + lcode
        + (
            f"    return (tau + FF_INERTIA * o->qdd_ref){plus};\n"
            if plus
            else "    return tau + FF_INERTIA * o->qdd_ref;\n"
        )
    )
    return CKind(kind, ("double z_hat;",), tuple(consts), init, step, helpers)


def fuzzy_ff_c(g, order: int = 2, reading: str = "consistent") -> CKind:
    """The fuzzy feed-forward with its residual DOB of
    :func:`fricjax.controllers.feedforward.fuzzy_ff` (Q-filter ``order``; any nodes and
    memberships; the adaptive scale when ``gamma > 0``)."""
    n = int(order)
    fz = g.fuzzy
    wc = 2.0 * math.pi * float(g.cutoff)
    mconsts, helpers = _memberships_c(fz)
    consts = [
        mconsts[0],
        ("KP", g.k_p),
        ("KD", g.k_d),
        ("WC", wc),
        ("J_WC", float(g.inertia) * wc),
        ("FF_INERTIA", g.ff_inertia),
        ("FF_VISCOUS", 0.0),  # the PD's own viscous feed-forward: none (d0 v_ff is in F_ff)
        ("DELAY", g.delay),
        ("SIGMA0", fz.sigma0),
        ("D0", fz.d0),
        ("ALPHA", np.asarray(fz.alpha, float)),
        ("GAMMA", g.gamma),
        ("THETA0", g.theta),
        ("THETA_MIN", g.theta_min),
        ("THETA_MAX", g.theta_max),
        ("F_SCALE", g.f_scale),
        ("LEAD", g.lead),
        *mconsts[1:],
    ]
    lconsts, lcode, plus = _load_c(g)
    consts += lconsts
    state = (
        "double z;",
        "double theta;",
        f"double y[{n}];",
        "double vlp;",
        "double tau1;",
        "double tau2;",
        "double f1;",
        "double f2;",
    )
    update, init = _observer_c(n, residual=True)
    init = (
        "    s->z = 0.0;\n    s->theta = THETA0;\n" + init + "    s->f1 = 0.0;\n    s->f2 = 0.0;\n"
    )
    step = f"""\
    int i;
    double mu[NODE_COUNT];
    const double v_ff = o->qd_ref + LEAD * o->qdd_ref;
    const double sz = SIGMA0 * s->z;
    const double f_ff = s->theta * sz + D0 * v_ff;
    const double e = o->q - o->q_ref;
    double tau, theta, alpha;
{update}    tau = ({_PD_TORQUE}
        + f_ff) + d_hat;
    theta = s->theta - GAMMA * o->dt * e * sz / F_SCALE;
    theta = theta > THETA_MIN ? theta : THETA_MIN;
    s->theta = theta < THETA_MAX ? theta : THETA_MAX;
    memberships(v_ff, mu);
    alpha = blend(mu, ALPHA);
    s->z = s->z + (alpha * s->z + v_ff) * o->dt * signed_phi1(alpha * o->dt);
    s->tau2 = s->tau1;
    s->tau1 = tau;
    s->f2 = s->f1;
    s->f1 = f_ff;
{lcode}    return tau{plus};
"""
    return CKind(
        f"fuzzy_ff(order={n}, nodes={int(np.size(fz.nodes))})",
        state,
        tuple(consts),
        init,
        step,
        helpers,
    )
