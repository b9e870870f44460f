"""The LMI's vertex matrices are the Jacobian of the loop the controller code runs."""

import numpy as np
import pytest

from fricjax.controllers import table2_proposed
from fricjax.design.loop_model import (
    closed_loop_jacobian,
    gains_from_state_feedback,
    local_matrices,
    loop_vertices,
    state_feedback_gain,
    vertex_corners,
)
from fricjax.plant import paper_joint, total_inertia


@pytest.fixture(scope="module")
def setup():
    j = paper_joint()
    return table2_proposed(j), float(total_inertia(j))


@pytest.mark.parametrize("friction", ["estimate", "exogenous"])
def test_jacfwd_equals_vertices(setup, friction):
    g, J = setup
    ds, dd = 1000.0, 0.01
    V = loop_vertices(g, J, ds, dd, friction=friction)
    K = state_feedback_gain(g)
    corners = vertex_corners(ds, dd)
    assert V.A.shape == (28, 3, 3)
    for k in range(28):
        i, (dsk, ddk) = k // 4, corners[k % 4]
        jac = closed_loop_jacobian(g, J, i, dsk, ddk, friction=friction)
        Acl = V.A[k] + V.B2[k] @ K
        np.testing.assert_allclose(jac, Acl, rtol=1e-12, atol=1e-9 * np.max(np.abs(Acl)))
        # open loop: the same Jacobian with K = 0 is A itself
        g0 = g._replace(k_p=0.0, k_d=0.0, k_z=0.0)
        np.testing.assert_allclose(
            closed_loop_jacobian(g0, J, i, dsk, ddk, friction=friction),
            V.A[k],
            rtol=1e-12,
            atol=1e-9 * np.max(np.abs(V.A[k])),
        )


def test_gain_mapping_roundtrip(setup):
    g, _ = setup
    back = gains_from_state_feedback(g, state_feedback_gain(g))
    assert (back.k_p, back.k_d, back.k_z) == pytest.approx((g.k_p, g.k_d, g.k_z))


def test_matches_paper_form_up_to_documented_factors(setup):
    """B2 = (s_l l_i, 0, 2 lambda / J): the factor 2 and 1/J of docs/lmi_model.md."""
    g, J = setup
    _, _, B2 = local_matrices(g, J, 3)
    assert B2[0, 0] == pytest.approx(-float(np.asarray(g.l)[3]))
    assert B2[2, 0] == pytest.approx(2 * 0.5 / J)


def test_synthesis_verified(setup):
    from fricjax.design.synthesize import builtin_params, synthesize_controller

    res, V, gs = synthesize_controller(*builtin_params())
    assert res.verified and gs is not None
    from fricjax.design.lmi import verify

    assert verify(res, V).ok
