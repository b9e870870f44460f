"""Friction models and the fuzzy local model (paper eq. 2 to 9)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fricjax.errors import ParameterError, ShapeError
from fricjax.friction import (
    DahlParams,
    LuGreParams,
    StribeckParams,
    exp_step,
    friction_step,
    steady_state,
    stribeck,
    stribeck_level,
)
from fricjax.fuzzy import (
    PAPER_NODES,
    FuzzyParams,
    Gaussian,
    Triangular,
    alpha_bounds,
    check_alpha_bounds,
    fuzzy_alpha,
    fuzzy_from_stribeck,
    fuzzy_steady_state,
    memberships,
    validate_fuzzy,
)

ST = StribeckParams(0.04, 0.05, 0.07, 0.08, 0.02, 2.0, 0.02)


def hold(model, v, dt, n, z0=0.0):
    """State and force after ``n`` steps at constant velocity (one compiled scan)."""

    def body(z, _):
        z, f = friction_step(model, z, v, dt)
        return z, f

    z, f = jax.lax.scan(body, jnp.asarray(z0), None, length=n)
    return z, f[-1]


nodes_strategy = (
    st.lists(st.floats(-1.0, 1.0, allow_nan=False), min_size=1, max_size=9, unique=True)
    .map(sorted)
    .filter(lambda x: len(x) == 1 or np.min(np.diff(x)) > 1e-4)
)


@settings(max_examples=25, deadline=None)
@given(nodes=nodes_strategy, v=st.floats(-5.0, 5.0, allow_nan=False), width=st.floats(0.1, 2.0))
def test_memberships_sum_to_one_everywhere(nodes, v, width):
    for m in (Triangular(), Gaussian(width)):
        mu = np.asarray(memberships(jnp.asarray(nodes), jnp.asarray(v), m))
        assert mu.shape == (len(nodes),)
        assert np.all(mu >= 0)
        assert abs(mu.sum() - 1.0) < 1e-12


def test_triangular_is_linear_interpolation():
    nodes = jnp.asarray(PAPER_NODES)
    values = jnp.arange(7.0) ** 2
    v = jnp.linspace(-0.7, 0.7, 301)
    mu = memberships(nodes, v)
    np.testing.assert_allclose(mu @ values, np.interp(v, nodes, values), atol=1e-12)
    # at a node the membership is the indicator of that node
    np.testing.assert_allclose(memberships(nodes, nodes), np.eye(7), atol=1e-15)


@pytest.mark.parametrize("membership", [Triangular(), Gaussian(0.3)])
def test_fuzzy_steady_state_hits_stribeck_nodes(membership):
    p = fuzzy_from_stribeck(ST, PAPER_NODES, 1e4, membership)
    nodes = jnp.asarray(PAPER_NODES)
    f = fuzzy_steady_state(p, nodes)
    if isinstance(membership, Triangular):
        np.testing.assert_allclose(f, stribeck(ST, nodes), rtol=1e-12, atol=1e-15)
    # (overlapping Gaussians blend in the v = 0 node, alpha = 0: eq. 8 alone is not exact there,
    # which is why identify/ refines alpha_i through the dynamics)
    # the steady state of the fuzzy model is that of its simulated dynamics (docs/design.md point 1)
    for v in (0.3, -0.05, 0.004):
        _, force = hold(p, v, 1e-3, 200)
        np.testing.assert_allclose(force, fuzzy_steady_state(p, v), rtol=1e-9)


def test_fuzzy_steady_state_near_zero_tends_to_neighbour_level():
    p = fuzzy_from_stribeck(ST, PAPER_NODES, 1e4)
    assert float(fuzzy_steady_state(p, 0.0)) == 0.0
    np.testing.assert_allclose(fuzzy_steady_state(p, 1e-9), stribeck_level(ST, 0.01), rtol=1e-6)
    np.testing.assert_allclose(fuzzy_steady_state(p, -1e-9), -stribeck_level(ST, -0.01), rtol=1e-6)


def test_eq8_alpha_within_bounds():
    sym = StribeckParams.symmetric(0.04, 0.07, 0.02, 2.0, 0.0)
    nodes = jnp.linspace(-0.5, 0.5, 11)
    p = fuzzy_from_stribeck(sym, nodes, 3e4)
    assert bool(jnp.all(check_alpha_bounds(p.alpha, nodes, 3e4, 0.04, 0.07)))
    lo, hi = alpha_bounds(nodes, 3e4, 0.04, 0.07)
    assert bool(jnp.all(lo <= hi))
    # a rate implying a level above the static one breaks the bound
    bad = p.alpha.at[2].set(p.alpha[2] * 0.5)
    assert not bool(check_alpha_bounds(bad, nodes, 3e4, 0.04, 0.07)[2])


def test_lugre_presliding_stiffness_is_sigma0():
    p = LuGreParams(ST, 2e4, 0.0)
    # 1e-10 rad of motion, far inside the presliding range g / sigma0 = 3.5e-6 rad, where the
    # local slope dF/dx = sigma0 (1 - sigma0 z / g) is sigma0 to 3e-5
    dt, v = 1e-6, 1e-6
    z, force = hold(p, v, dt, 100)
    x = 100 * dt * v
    g = float(stribeck_level(ST, v))
    # at constant v, z(x) = (g / sigma0) (1 - exp(-sigma0 x / g)) exactly
    np.testing.assert_allclose(z, g / 2e4 * -np.expm1(-2e4 * x / g), rtol=1e-12)
    spring = force - ST.fv * v  # the viscous part is 1 % of the force here
    np.testing.assert_allclose(spring / (x - dt * v / 2), 2e4, rtol=1e-4)


@pytest.mark.parametrize("v", [-0.3, -0.01, 0.002, 0.05, 0.5])
def test_lugre_steady_state_is_stribeck(v):
    p = LuGreParams(ST, 1e5, 30.0)
    _, f = hold(p, v, 1e-3, 500)
    np.testing.assert_allclose(f, stribeck(ST, v), rtol=1e-10)
    np.testing.assert_allclose(steady_state(p, v), stribeck(ST, v))


@pytest.mark.parametrize("sigma0", [1e2, 1e4, 1e6, 1e8])
def test_exp_step_stable_and_exact_at_any_step(sigma0):
    p = DahlParams(sigma0, 0.05)
    for dt in (1e-6, 1e-3, 1.0):
        z, f = friction_step(p, 0.0, 0.2, dt)
        a = sigma0 * 0.2 / 0.05
        np.testing.assert_allclose(z, 0.2 / a * (1 - np.exp(-a * dt)), rtol=1e-12)
        assert np.isfinite(f) and abs(f) <= 0.05 * (1 + 1e-12)


def test_exp_step_average_matches_quadrature():
    z0, v, a, dt = 1e-5, 0.1, 3e3, 2e-3
    z1, zavg = exp_step(z0, v, a, dt)
    t = np.linspace(0, dt, 20001)
    zt = v / a + (z0 - v / a) * np.exp(-a * t)
    np.testing.assert_allclose(z1, zt[-1], rtol=1e-12)
    np.testing.assert_allclose(zavg, np.trapezoid(zt, t) / dt, rtol=1e-8)
    for x in (0.0, 1e-9, 1e-3, 0.0099, 0.0101):  # series/closed form agree across the switch
        z1, zavg = exp_step(z0, v, x / dt, dt)
        a = max(x / dt, 1e-300)
        ref1 = z0 + (v - a * z0) * dt * (-np.expm1(-x) / x if x else 1.0)
        np.testing.assert_allclose(z1, ref1, rtol=1e-13)


def test_gradients_at_and_around_zero_velocity_are_finite():
    lugre = LuGreParams(StribeckParams.symmetric(0.04, 0.07, 0.02, 0.6, 0.02), 1e4, 20.0)
    fz = fuzzy_from_stribeck(ST, PAPER_NODES, 1e4)
    for model in (lugre, fz, DahlParams(1e4, 0.05), ST):
        for v in (0.0, 1e-12, -1e-12, 1e-3, -1e-3):
            g = jax.grad(lambda v, m=model: friction_step(m, 1e-6, v, 1e-4)[1])(v)
            assert np.isfinite(g), (type(model).__name__, v)
            gs = jax.grad(lambda v, m=model: steady_state(m, v))(v)
            assert np.isfinite(gs), (type(model).__name__, v)
    # parameter gradients too, against central differences
    for v in (0.0, 1e-3, -0.2):

        def f(s0, v=v):
            return fuzzy_steady_state(fz._replace(alpha=fz.alpha * s0 / 1e4), v)

        g = jax.grad(f)(1e4)
        fd = (f(1e4 + 1.0) - f(1e4 - 1.0)) / 2.0
        np.testing.assert_allclose(g, fd, rtol=1e-6, atol=1e-14)


def test_fuzzy_alpha_zero_at_zero_node():
    p = fuzzy_from_stribeck(ST, PAPER_NODES, 1e4)
    assert float(fuzzy_alpha(p, 0.0)) == 0.0
    assert bool(jnp.all(p.alpha <= 0))


@pytest.mark.parametrize(
    "nodes, alpha, sigma0, err, field",
    [
        ([0.0, -0.1, 0.1], [0.0, -1.0, -1.0], 1e4, ParameterError, "nodes"),
        ([-0.1, 0.0, 0.0], [-1.0, 0.0, 0.0], 1e4, ParameterError, "nodes"),
        ([-0.1, 0.0, 0.1], [-1.0, 0.0], 1e4, ShapeError, "alpha"),
        ([-0.1, 0.0, 0.1], [-1.0, 0.0, 2.0], 1e4, ParameterError, "alpha"),
        ([-0.1, 0.0, 0.1], [-1.0, 0.0, -1.0], -1.0, ParameterError, "sigma0"),
    ],
)
def test_fuzzy_bad_input(nodes, alpha, sigma0, err, field):
    with pytest.raises(err, match=field):
        validate_fuzzy(FuzzyParams(jnp.asarray(nodes), jnp.asarray(alpha), sigma0, 0.0))
