"""Every friction model and every controller runs under jit, vmap and grad, in float64.

One closed-loop simulator serves them all; batching is ``vmap`` of the single case.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from fricjax.controllers import TABLE2_PD, controller_for, dob_gains, table2_proposed
from fricjax.controllers.feedforward import fuzzy_ff_gains
from fricjax.friction import DahlParams, LuGreParams, StribeckParams
from fricjax.fuzzy import fuzzy_from_stribeck
from fricjax.plant import Joint, paper_joint, rigid
from fricjax.reference import paper_reference
from fricjax.simulate import rms_error, simulate

REF = paper_reference(duration=0.3)
ST = StribeckParams.symmetric(0.042, 0.067, 0.02, 2.0, 0.02)
MODELS = {
    "stribeck": ST._replace(fc_pos=0.002, fc_neg=0.002, fs_pos=0.003, fs_neg=0.003),
    "dahl": DahlParams(1e4, 0.042),
    "lugre": LuGreParams(ST, 1e4, 12.6),
    "fuzzy": fuzzy_from_stribeck(ST, sigma0=1e4),
}
JOINT = paper_joint()
CONTROLLERS = {
    "pd": TABLE2_PD,
    "dob": dob_gains(3.6, 0.21, 0.01, 0.02, 20.0, delay=1.0),
    "proposed": table2_proposed(JOINT),
    "dob_ff": dob_gains(100.0, 0.5, 0.01, 0.02, 5.0, ff_inertia=0.01, ff_viscous=0.02, delay=1.0),
    "fuzzy_ff": fuzzy_ff_gains(JOINT, k_p=100.0, k_d=0.5, cutoff=5.0, theta=0.85),
    "fuzzy_ff_adaptive": fuzzy_ff_gains(
        JOINT, k_p=100.0, k_d=0.5, cutoff=5.0, theta=0.85, gamma=2000.0, theta_max=1.5
    ),
}


def _check_all_transforms(joint, gains, scale_field):
    """jit, vmap over a gain and over the joint, and grad w.r.t. a gain and a joint parameter."""
    controller = controller_for(gains)

    def loss(s, inertia):
        g = gains._replace(**{scale_field: getattr(gains, scale_field) * s})
        j = joint._replace(inertia=inertia)
        return rms_error(simulate(j, controller, g, REF))

    single = jax.jit(loss)(1.0, joint.inertia)
    assert single.dtype == jnp.float64 and np.isfinite(float(single))
    batch = jax.jit(jax.vmap(loss))(jnp.array([1.0, 1.1]), jnp.array([joint.inertia] * 2))
    # vmap may round differently from the single run: e = q - q_ref cancels positions of
    # ~|q_ref| down to the RMS, so a few ulps of q are eps |q_ref| / RMS relative in the RMS.
    ulps = np.finfo(float).eps * float(jnp.max(jnp.abs(REF.q))) / float(single)
    np.testing.assert_allclose(batch[0], single, rtol=max(1e-12, 16 * ulps))
    assert float(batch[1]) != float(batch[0])
    grads = jax.jit(jax.grad(loss, argnums=(0, 1)))(1.0, joint.inertia)
    assert all(g.dtype == jnp.float64 and np.isfinite(float(g)) for g in grads)
    assert float(grads[0]) != 0.0 and float(grads[1]) != 0.0


@pytest.mark.parametrize("model", list(MODELS))
def test_every_friction_model_under_jit_vmap_grad(model):
    joint = rigid(JOINT)._replace(friction=MODELS[model])
    _check_all_transforms(joint, TABLE2_PD, "kp")


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_every_controller_under_jit_vmap_grad(name):
    gains = CONTROLLERS[name]
    field = {
        "pd": "kp",
        "dob": "kp",
        "proposed": "k_z",
        "dob_ff": "ff_viscous",
        "fuzzy_ff": "theta",
        "fuzzy_ff_adaptive": "gamma",
    }[name]
    _check_all_transforms(JOINT, gains, field)


def test_plain_joint_constructor_defaults():
    """A user-built joint with only inertia and friction has no drive limits by default."""
    joint = Joint(0.01, MODELS["lugre"])
    traj = simulate(joint, controller_for(TABLE2_PD), TABLE2_PD, REF)
    assert traj.q.dtype == jnp.float64
    assert float(traj.status.saturated_fraction) == 0.0
