"""Controllers: hand-computed steps, observer convergence, readings, bad input, jit/vmap/grad."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from fricjax.controllers import (
    READINGS,
    TABLE2_L,
    TABLE2_PD,
    DOBGains,
    PDGains,
    dob,
    dob_gains,
    gains_from_dict,
    gains_to_dict,
    pd,
    proposed,
    table2_proposed,
    validate_gains,
)
from fricjax.design.loop_model import fuzzy_plant_matrix
from fricjax.errors import ParameterError, ShapeError
from fricjax.fuzzy import memberships
from fricjax.plant import Joint, paper_joint, total_inertia, without_limits
from fricjax.reference import constant_velocity, paper_reference
from fricjax.sensor import Sensor
from fricjax.simulate import Observation, simulate


def obs(**kw):
    base = dict(t=0.0, dt=1e-3, q=0.0, qd=0.0, q_ref=0.0, qd_ref=0.0, qdd_ref=0.0)
    base.update(kw)
    return Observation(**{k: jnp.asarray(v, float) for k, v in base.items()})


@pytest.fixture(scope="module")
def joint():
    return paper_joint()


@pytest.fixture(scope="module")
def table2(joint):
    return table2_proposed(joint)


@pytest.fixture(scope="module")
def ref():
    return paper_reference()


def test_factories_cached():
    assert pd() is pd() and dob(2) is dob(2) and proposed() is proposed("consistent")


def test_pd_hand_step():
    g = PDGains(3.6, 0.21, 0.01)
    _, tau, aux = pd().step(g, (), obs(q=0.1, qd=0.5, q_ref=0.12, qd_ref=0.4, qdd_ref=2.0))
    assert float(tau) == pytest.approx(-3.6 * (-0.02) - 0.21 * 0.1 + 0.01 * 2.0)


def test_dob_hand_step():
    g = DOBGains(1.0, 0.1, 0.01, 0.02, 20.0, 0.0, 1.0)
    o0 = obs(qd=0.3)
    s = dob(2).init(g, o0)
    s = s._replace(
        y=jnp.array([0.05, 0.04]),
        tau1=jnp.asarray(0.2),
        tau2=jnp.asarray(0.1),
        vlp=jnp.asarray(0.25),
    )
    o = obs(q=0.01, qd=0.3, q_ref=0.0, qd_ref=0.3)
    s2, tau, aux = dob(2).step(g, s, o)
    wc = 2 * math.pi * 20.0
    b = math.exp(-wc * 1e-3)
    x1 = (0.1 - 0.02 * 0.3) - 0.01 * wc * (0.3 - 0.25)  # delay 1: the older command
    assert float(aux.d_hat) == pytest.approx(0.04)
    assert float(tau) == pytest.approx(-1.0 * 0.01 + 0.04)
    np.testing.assert_allclose(s2.y, [b * 0.05 + (1 - b) * x1, b * 0.04 + (1 - b) * 0.05])
    assert float(s2.tau1) == pytest.approx(float(tau)) and float(s2.tau2) == pytest.approx(0.2)


def test_dob_rejects_constant_disturbance():
    """On a rigid frictionless joint with a constant load, d_hat converges to the load."""
    j = Joint(
        0.01,
        __import__("fricjax.friction", fromlist=["x"]).StribeckParams.symmetric(
            1e-12, 1e-12, 0.1, 2.0, 0.0
        ),
        bias=0.05,
        sensor=Sensor(math.inf, math.inf),
    )
    r = constant_velocity([0.0], hold=1.0, ramp=0.1)
    tr = simulate(j, dob(2), dob_gains(2.0, 0.2, 0.01, 0.0, 10.0), r)
    assert float(tr.aux.d_hat[-1]) == pytest.approx(0.05, rel=1e-3)


def test_proposed_hand_step(table2):
    g = table2
    o = obs(q=0.101, qd=0.004, q_ref=0.1, qd_ref=0.005)
    z0 = 2e-6
    state = proposed().init(g, o)._replace(z_hat=jnp.asarray(z0))
    s2, tau, aux = proposed().step(g, state, o)
    mu = np.asarray(memberships(g.fuzzy.nodes, 0.004))
    alpha, l = mu @ np.asarray(g.fuzzy.alpha), mu @ np.asarray(TABLE2_L)
    kap, kapp = mu @ np.asarray(g.kappa), mu @ np.asarray(g.kappa_prime)
    e, ed, v = 0.001, -0.001, 0.004
    ts = -(1.8 * e + 0.14 * ed) - 1574.9 * z0  # consistent: tau* = -K X
    F_hat = 0.5 * ts - kapp * e + 1e4 * z0 + 0.02 * v
    assert float(aux.tau_star) == pytest.approx(ts)
    assert float(tau) == pytest.approx(0.5 * ts + F_hat)
    # z_hat' = alpha z - kappa e + v - l tau*, integrated exactly (a z + b held over dt)
    a = alpha + l * 1574.9
    bb = -kap * e + v - l * (-(1.8 * e + 0.14 * ed))
    z1 = math.exp(a * 1e-3) * z0 + bb * math.expm1(a * 1e-3) / a
    assert float(s2.z_hat) == pytest.approx(z1, rel=1e-10)


@pytest.mark.slow
def test_observer_converges_on_fuzzy_plant(table2):
    """Plant friction = the controller's fuzzy model; with l = kappa = 0 the estimate converges
    during constant-velocity holds (to 1e-6 of the friction level)."""
    fz = table2.fuzzy
    j = Joint(0.01, fz, sensor=Sensor(math.inf, math.inf))
    g = table2._replace(l=jnp.zeros(7), kappa=jnp.zeros(7), kappa_prime=jnp.zeros(7))
    r = constant_velocity([0.05, -0.2], hold=1.5, ramp=0.3)
    tr = simulate(j, proposed(), g, r)
    t = np.asarray(tr.t)
    err = np.abs(np.asarray(tr.aux.friction_hat) - np.asarray(tr.friction))
    level = np.max(np.abs(np.asarray(tr.friction)))
    for t_end in (0.5 + 0.3 + 1.5, 0.5 + 2 * 0.3 + 3.0):  # ends of the two holds
        m = (t > t_end - 0.3) & (t < t_end - 0.01)
        assert np.max(err[m]) < 1e-6 * level


def test_z_hat_bounded_through_reversals(joint, table2, ref):
    tr = simulate(joint, proposed(), table2, ref)
    fs = float(joint.friction.stribeck.fs_pos)
    assert not bool(tr.status.diverged)
    assert float(np.max(np.abs(tr.aux.z_hat))) * float(table2.fuzzy.sigma0) < 2 * fs


def test_readings_stability(joint, table2, ref):
    """Literal eq. 12 (tau* = +k_z z_hat with -l tau*) has an observer mode that runs away at
    ~ +7000 /s near v = 0; in the consistent reading the observer's own rate is negative at every
    node and no frozen mode is within a hundredth of that. (That the consistent loop does not
    diverge when simulated is test_readings_simulated.)"""
    J = total_inertia(joint)
    node0 = 3
    lit = np.max(np.linalg.eigvals(fuzzy_plant_matrix(table2, J, node0, reading="literal")).real)
    assert lit > 1000.0  # ~ +4.5 * 1574.9 = +7087 /s
    for i in range(len(table2.fuzzy.nodes)):
        lit_i = np.max(np.linalg.eigvals(fuzzy_plant_matrix(table2, J, i, reading="literal")).real)
        con_i = np.max(np.linalg.eigvals(fuzzy_plant_matrix(table2, J, i)).real)
        assert con_i < max(0.0, 0.01 * lit_i), (i, con_i, lit_i)
    # consistent: the observer's own rate alpha + l k_z is negative at every node
    l = np.asarray(TABLE2_L)
    assert np.all(np.asarray(table2.fuzzy.alpha) + l * 1574.9 <= 0)


@pytest.mark.slow
def test_readings_simulated(joint, table2, ref):
    """In the simulated loop the literal reading's observer runs away (|z_hat| ~ 1e2 rad, the
    torque saturates in bursts) while the consistent one stays at the friction level."""
    from fricjax.metrics import chatter

    tl = simulate(joint, proposed("literal"), table2, ref)
    tc = simulate(joint, proposed("consistent"), table2, ref)
    assert float(np.max(np.abs(tl.aux.z_hat))) > 1e3 * float(np.max(np.abs(tc.aux.z_hat)))
    assert float(chatter(tl)) > 100 * float(chatter(tc))


@pytest.mark.slow
def test_table2_beats_pd_by_3x(joint, table2, ref):
    from fricjax.simulate import rms_error

    rp = float(rms_error(simulate(joint, pd(), TABLE2_PD, ref)))
    rq = float(rms_error(simulate(joint, proposed(), table2, ref)))
    assert rp / rq >= 3.0


def test_bad_inputs(joint, table2):
    with pytest.raises(ShapeError, match="l"):
        table2_proposed(joint, l=(0.0, -1.0, 0.0))
    with pytest.raises(ParameterError, match="lam"):
        validate_gains(table2._replace(lam=-0.5))
    with pytest.raises(ShapeError, match="kappa"):
        validate_gains(table2._replace(kappa=jnp.zeros(5)))
    with pytest.raises(ParameterError, match="cutoff.*Nyquist"):
        dob_gains(3.6, 0.21, 0.01, 0.02, 600.0, dt=1e-3)
    with pytest.raises(ParameterError, match="reading"):
        proposed("nonsense")


def test_gains_json_roundtrip(table2):
    for g in (TABLE2_PD, dob_gains(1, 0.1, 0.01, 0.02, 20), table2):
        back = gains_from_dict(gains_to_dict(g))
        for a, b in zip(jax.tree_util.tree_leaves(g), jax.tree_util.tree_leaves(back)):
            np.testing.assert_allclose(a, b)


@pytest.mark.slow
def test_jit_vmap_grad(table2):
    """vmap over gains and grad of the RMS w.r.t. k_p through the simulator (short run)."""
    from fricjax.simulate import rms_error

    j = without_limits(paper_joint())
    r = paper_reference()
    r = r._replace(**{k: getattr(r, k)[:800] for k in r._fields})

    def cost(kp):
        return rms_error(simulate(j, proposed(), table2._replace(k_p=kp), r), t0=0.5)

    vals = jax.vmap(cost)(jnp.array([1.8, 3.6]))
    assert vals.shape == (2,) and np.all(np.isfinite(vals))
    g = jax.jacfwd(cost)(1.8)  # forward mode: one tangent, no stored residuals
    h = 1e-3
    fd = (cost(1.8 + h) - cost(1.8 - h)) / (2 * h)
    # central differences at h = 1e-3 are O(h^2) off: measured 3.1e-8 relative (3.6e-10 at
    # h = 1e-4), so forward mode must agree to 1e-7
    assert np.isfinite(g) and g != 0 and g == pytest.approx(float(fd), rel=1e-7)


def test_readings_table_complete():
    assert {"consistent", "literal", "b2_sign"} <= set(READINGS)


def test_table2_l_carried_to_other_nodes():
    """An identified model with more nodes gets Table II's l(v) schedule at its nodes."""
    import jax.numpy as jnp
    import numpy as np

    from fricjax.controllers import TABLE2_L, table2_proposed
    from fricjax.fuzzy import PAPER_NODES, fuzzy_from_stribeck, memberships
    from fricjax.plant import paper_joint

    nodes = np.concatenate([-np.geomspace(0.6, 0.004, 6), [0.0], np.geomspace(0.004, 0.6, 6)])
    fz = fuzzy_from_stribeck(paper_joint().friction.stribeck, nodes, 1e4)
    g = table2_proposed(fz)
    assert g.l.shape == (13,)
    v = jnp.linspace(-0.7, 0.7, 57)
    on_paper = memberships(jnp.asarray(PAPER_NODES), v) @ jnp.asarray(TABLE2_L)
    np.testing.assert_allclose(
        memberships(fz.nodes, nodes) @ g.l,
        memberships(jnp.asarray(PAPER_NODES), nodes) @ jnp.asarray(TABLE2_L),
    )
    assert float(jnp.max(jnp.abs(g.l))) <= float(jnp.max(jnp.abs(on_paper))) + 1e-12
