"""The closed-loop simulator (fricjax.simulate) and the built-in joint (fricjax.plant)."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from fricjax.controllers import TABLE2_PD, PDGains, pd
from fricjax.errors import FricjaxTypeError, ParameterError, ShapeError
from fricjax.friction import LuGreParams, StribeckParams
from fricjax.fuzzy import FuzzyParams, fuzzy_from_stribeck
from fricjax.plant import (
    Joint,
    Transmission,
    paper_joint,
    resonance_hz,
    rigid,
    total_inertia,
    without_coulomb,
)
from fricjax.reference import Reference, paper_reference, reversals
from fricjax.simulate import Controller, _simulate, rms_error, simulate

# An open-loop torque replay: gains are the torque sequence (N m, (n,)).
REPLAY = Controller(lambda g, o: jnp.asarray(0), lambda g, k, o: (k + 1, g[k], ()))


def _swing(n=250, amp=0.05, f=5.0):
    t = 1e-3 * np.arange(n)
    w = 2 * np.pi * f
    return Reference(
        t, amp * (1 - np.cos(w * t)), amp * w * np.sin(w * t), amp * w * w * np.cos(w * t)
    )


def _radau(joint, t, tau, q0):
    """Independent reference: the same joint as an ODE, scipy Radau per zero-order-held period."""
    fr, tr = joint.friction, joint.transmission
    st = fr.stribeck

    def g(v):
        fc, fs = (st.fc_pos, st.fs_pos) if v >= 0 else (st.fc_neg, st.fs_neg)
        return fc + (fs - fc) * math.exp(-((abs(v) / st.vs) ** st.delta))

    def rhs(_, x, u):
        q, v, z, ql, vl = x
        zd = v - fr.sigma0 * abs(v) / g(v) * z
        force = fr.sigma0 * z + fr.sigma1 * zd + st.fv * v
        load = (
            u
            - force
            - joint.bias
            - joint.ripple_amplitude * math.sin(2 * math.pi * q / joint.ripple_period)
        )
        if tr is None:
            return [v, load / joint.inertia, zd, v, load / joint.inertia]
        spring = tr.stiffness * (q - ql) + tr.damping * (v - vl)
        return [v, (load - spring) / joint.inertia, zd, vl, spring / tr.link_inertia]

    x = np.array([q0, 0.0, 0.0, q0, 0.0])
    out = [x[0]]
    for k in range(len(t) - 1):
        sol = solve_ivp(
            rhs, (t[k], t[k + 1]), x, method="Radau", rtol=1e-10, atol=1e-13, args=(tau[k],)
        )
        x = sol.y[:, -1]
        out.append(x[0])
    return np.array(out)


@pytest.mark.parametrize("compliant", [False, pytest.param(True, marks=pytest.mark.slow)])
def test_simulator_matches_radau(compliant):
    joint = paper_joint(current_lag=0.0, delay=0.0, torque_noise=0.0)
    if not compliant:
        joint = rigid(joint)
    ref = _swing()
    # a closed-loop torque sequence with two reversals and a stick phase, then replayed
    closed = simulate(joint, pd(), PDGains(20.0, 0.5), ref)
    tau = np.asarray(closed.tau)
    q_ode = _radau(joint, np.asarray(ref.t), tau, float(ref.q[0]))
    assert np.ptp(q_ode) > 0.05 and np.sum(np.diff(np.sign(np.asarray(closed.qd))) != 0) >= 2
    errs = {}
    for substeps in (10, 20):
        traj = simulate(joint, REPLAY, jnp.asarray(tau), ref, substeps=substeps)
        np.testing.assert_array_equal(traj.tau, tau)
        errs[substeps] = float(np.max(np.abs(np.asarray(traj.q) - q_ode)))
    # second order: halving the sub-step divides the error by about 4
    assert errs[20] < 1e-6, errs
    assert 2.5 < errs[10] / errs[20] < 6.0, errs


def test_paper_joint_calibration():
    """(a) PD with Table II gains is of the paper's order; (b) friction dominates that error."""
    joint, ref = paper_joint(), paper_reference()
    rms = float(rms_error(simulate(joint, pd(), TABLE2_PD, ref)))
    # documented 0.01262 (docs/joint.md, README); over torque-noise seeds 0..5 it scatters
    # 0.012621..0.012654, so a change of the joint or the loop that moves it by 2e-4 fails
    assert rms == pytest.approx(0.01262, abs=5e-5), rms
    no_coulomb = float(rms_error(simulate(without_coulomb(joint), pd(), TABLE2_PD, ref)))
    assert no_coulomb <= rms / 3, (rms, no_coulomb)
    assert 15 < resonance_hz(joint) < 45
    np.testing.assert_allclose(total_inertia(joint), 0.01)


@pytest.mark.slow
def test_hard_pd_still_leaves_friction_error_at_reversals():
    """(c) PD pushed to the joint's limits still shows the friction error at reversals."""
    joint, ref = paper_joint(), paper_reference(duration=4.0)
    j = total_inertia(joint)
    bw = jnp.array([3.0, 6.0, 9.0, 12.0, 15.0])  # loop bandwidth [Hz], damping 0.7
    gains = PDGains(j * (2 * jnp.pi * bw) ** 2, 2 * 0.7 * j * 2 * jnp.pi * bw, 0.0 * bw, 0.0 * bw)
    run = jax.jit(jax.vmap(lambda jt, g: simulate(jt, pd(), g, ref), in_axes=(None, 0)))
    batch = run(joint, gains)
    rms = np.asarray(rms_error(batch))
    chatter = np.asarray(jnp.std(jnp.diff(batch.tau, axis=-1), axis=-1))
    ok = ~np.asarray(batch.status.diverged) & (chatter < 0.05 * joint.torque_limit)
    best = int(np.argmin(np.where(ok, rms, np.inf)))
    assert best > 0  # harder than the gentlest PD
    # the friction-induced error: the same loop on the joint without Coulomb/Stribeck friction
    free = run(without_coulomb(joint), gains)
    e = np.abs(np.asarray(batch.q[best] - free.q[best]))
    t, qd_ref = np.asarray(ref.t), np.asarray(ref.qd)
    rev = np.flatnonzero((np.diff(np.sign(qd_ref)) != 0) & (t[1:] > 0.6))
    assert rev.size >= 1
    near = np.zeros_like(t, bool)
    for k in rev:
        near[max(k - 100, 0) : k + 300] = True
    scored = t >= 0.5
    counts = 2 * np.pi / joint.sensor.counts_per_rev
    free_rms = float(rms_error(free)[best])
    peak = e[near & scored].max()
    # visible: far above the encoder resolution, and larger than the whole error the same loop
    # has without Coulomb/Stribeck friction
    assert peak > 50 * counts, (peak, counts)
    assert peak > 2 * free_rms, (peak, free_rms)


def test_vmap_divergence_is_data_and_isolated():
    # no torque limit, so that positive feedback (kp < 0) really diverges
    joint, ref = rigid(paper_joint(torque_limit=math.inf)), paper_reference(duration=1.0)
    gains = PDGains(
        jnp.array([3.6, -50.0, 3.6]), jnp.array([0.21, 0.21, 0.5]), jnp.zeros(3), jnp.zeros(3)
    )
    batch = jax.vmap(lambda g: simulate(joint, pd(), g, ref))(gains)
    assert list(np.asarray(batch.status.diverged)) == [False, True, False]
    assert int(batch.status.diverged_at[1]) > 0
    assert np.all(np.isfinite(np.asarray(batch.q)))
    single = simulate(joint, pd(), PDGains(3.6, 0.21), ref)
    np.testing.assert_allclose(batch.q[0], single.q, rtol=0, atol=1e-14)


def test_gradients_match_finite_differences():
    # an ideal encoder: the quantizer's straight-through gradient ignores count flips, which
    # finite differences see; everything else (compliance, delay, noise, lag) is on
    joint = paper_joint(sensor=paper_joint().sensor._replace(counts_per_rev=math.inf))
    ref = paper_reference(duration=1.0)

    @jax.jit
    def loss(theta):
        kp, kd, sigma0, inertia = theta
        j = joint._replace(friction=joint.friction._replace(sigma0=sigma0), inertia=inertia)
        return rms_error(simulate(j, pd(), PDGains(kp, kd), ref))

    theta = jnp.array([3.6, 0.21, 1e4, 0.004])
    fwd = jax.jit(jax.jacfwd(loss))(theta)
    rev = jax.jit(jax.grad(loss))(theta)
    np.testing.assert_allclose(fwd, rev, rtol=1e-8)
    for i, h in enumerate([1e-5, 1e-6, 1e-1, 1e-8]):
        e = jnp.zeros(4).at[i].set(h)
        fd = (loss(theta + e) - loss(theta - e)) / (2 * h)
        np.testing.assert_allclose(fwd[i], fd, rtol=1e-4, err_msg=f"parameter {i}")


def test_gradient_at_rest_and_through_stiction_is_finite():
    """A joint starting at rest (v = 0) and held in stiction: no NaN anywhere."""
    joint = rigid(paper_joint())
    ref = Reference(*(jnp.asarray(x) for x in reversals(1e-5, 2.0, cycles=2)))

    def loss(kp):
        return jnp.sum(simulate(joint, pd(), PDGains(kp, 0.2), ref).friction ** 2)

    assert np.isfinite(float(jax.grad(loss)(3.6)))
    assert np.isfinite(float(jax.jacfwd(loss)(3.6)))


def test_no_recompile_for_new_values():
    joint, ref = paper_joint(), paper_reference(duration=0.5)
    simulate(joint, pd(), TABLE2_PD, ref)
    before = _simulate._cache_size()
    other = joint._replace(inertia=0.005, friction=joint.friction._replace(sigma0=2e4))
    simulate(other, pd(), PDGains(5.0, 0.3), ref, key=jax.random.PRNGKey(3))
    assert _simulate._cache_size() == before
    assert pd() is pd()


@pytest.mark.parametrize(
    "kwargs, err, field",
    [
        (dict(joint=paper_joint(inertia=-0.01)), ParameterError, "inertia"),
        (dict(joint=paper_joint(inertia=0.0)), ParameterError, "inertia"),
        (dict(dt=0.0), ParameterError, "dt"),
        (dict(dt=-1e-3), ParameterError, "dt"),
        (dict(substeps=0), ParameterError, "substeps"),
        (dict(joint=paper_joint(torque_limit=-1.0)), ParameterError, "torque_limit"),
        (dict(joint=paper_joint(delay=0.5)), ParameterError, "delay"),
        (
            dict(joint=paper_joint(transmission=Transmission(0.006, -1.0, 0.0))),
            ParameterError,
            "stiffness",
        ),
        (
            dict(
                joint=paper_joint(
                    friction=LuGreParams(StribeckParams.symmetric(0.04, 0.06, 0.02), -1e4, 1.0)
                )
            ),
            ParameterError,
            "sigma0",
        ),
        (
            dict(
                joint=paper_joint(
                    friction=FuzzyParams(jnp.array([0.1, 0.0]), jnp.array([-1.0, 0.0]), 1e4, 0.0)
                )
            ),
            ParameterError,
            "nodes",
        ),
        (dict(joint=paper_joint(friction="lugre")), FricjaxTypeError, "friction"),
        (
            dict(
                joint=paper_joint(
                    friction=LuGreParams(StribeckParams.symmetric(0.04, 0.06, 0.02), 1e8, 1.0)
                )
            ),
            ParameterError,
            "substeps",
        ),
        (dict(disturbance=jnp.zeros(3)), ShapeError, "disturbance"),
        (dict(reference="paper"), FricjaxTypeError, "reference"),
        (dict(dt=2e-3), ParameterError, "reference.t"),
    ],
)
def test_bad_input_is_a_clear_error(kwargs, err, field):
    args = dict(joint=paper_joint(), reference=paper_reference(duration=0.2))
    args.update(kwargs)
    joint, ref = args.pop("joint"), args.pop("reference")
    with pytest.raises(err, match=field) as info:
        simulate(joint, pd(), TABLE2_PD, ref, **args)
    assert isinstance(info.value, (ValueError, TypeError))
    assert "\n" not in str(info.value) and ";" in str(info.value)


def test_joint_variants_run():
    """Rigid, compliant, fuzzy-friction and static-friction joints all simulate."""
    ref = paper_reference(duration=0.5)
    fz = fuzzy_from_stribeck(paper_joint().friction.stribeck, sigma0=1e4)
    for joint in (
        paper_joint(),
        rigid(paper_joint()),
        paper_joint(friction=fz),
        Joint(0.01, StribeckParams.symmetric(0.01, 0.015, 0.02, 2.0, 0.02)),
    ):
        traj = simulate(joint, pd(), TABLE2_PD, ref)
        assert not bool(traj.status.diverged)
        assert float(rms_error(traj, t0=0.1)) < 0.05
