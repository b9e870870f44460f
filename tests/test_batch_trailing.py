"""The batched trailing-axis loop (``fricjax.simulate.simulate_trailing``, the layout of
``simulate_batch`` and the sweep) against ``jax.vmap(simulate)``, for every controller kind.

Both run the same ``period`` of the closed loop; only the nesting of ``vmap`` and ``scan``
differs, so every field must agree to rounding (1e-12 relative) and the statuses exactly. The
batch: perturbed two-mass joints (inertia, Coulomb level, bristle stiffness, gear stiffness),
the third without a torque limit, and for PD that run with an unstable gain, so a diverged
status (and its frozen state) is compared too.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import fricjax  # noqa: F401  (float64, XLA options)
from fricjax.batch import simulate_batch
from fricjax.controllers import TABLE2_PD, dob, pd, proposed, table2_proposed
from fricjax.controllers.feedforward import fuzzy_ff, fuzzy_ff_gains
from fricjax.controllers.presets import table2_dob
from fricjax.plant import paper_joint
from fricjax.reference import paper_reference
from fricjax.simulate import simulate

JOINT = paper_joint()
B = 4


def _joints():
    rng = np.random.default_rng(7)
    f = rng.uniform(0.8, 1.25, (B, 4))
    fr, st, tr = JOINT.friction, JOINT.friction.stribeck, JOINT.transmission
    js = [
        JOINT._replace(
            inertia=JOINT.inertia * a,
            friction=fr._replace(stribeck=st._replace(fc_pos=st.fc_pos * b), sigma0=fr.sigma0 * c),
            transmission=tr._replace(stiffness=tr.stiffness * d),
            torque_limit=1e12 if i == 2 else JOINT.torque_limit,  # no limit: PD's 2 diverges
        )
        for i, (a, b, c, d) in enumerate(f)
    ]
    return jax.tree_util.tree_map(lambda *xs: jnp.asarray(np.array(xs, dtype=float)), *js)


def _kinds():
    pd_gains = TABLE2_PD._replace(kp=jnp.array([TABLE2_PD.kp, TABLE2_PD.kp, 1e9, TABLE2_PD.kp]))
    return {
        "pd": (pd(), pd_gains),
        "dob": (dob(), table2_dob(JOINT)),
        "proposed": (proposed(), table2_proposed(JOINT)),
        "fuzzy_ff": (fuzzy_ff(), fuzzy_ff_gains(JOINT, k_p=100.0, k_d=0.5, cutoff=5.0, theta=0.85)),
    }


@pytest.mark.parametrize("kind", ["pd", "dob", "proposed", "fuzzy_ff"])
def test_trailing_batch_equals_vmap_of_simulate(kind):
    ctrl, gains = _kinds()[kind]
    joints, ref = _joints(), paper_reference(duration=0.25)
    keys = jax.random.split(jax.random.PRNGKey(3), B)
    if kind == "pd":  # kp batched, the other gains shared
        g_axes = jax.tree_util.tree_map(lambda x: 0 if np.ndim(x) else None, gains)
    else:  # array-valued gains (fuzzy models): every run a copy
        gains = jax.tree_util.tree_map(lambda x: jnp.stack([jnp.asarray(x)] * B), gains)
        g_axes = 0
    old = jax.jit(
        jax.vmap(lambda j, g, k: simulate(j, ctrl, g, ref, key=k), in_axes=(0, g_axes, 0))
    )(joints, gains, keys)
    new = simulate_batch(joints, ctrl, gains, ref, keys=keys, devices=jax.local_devices()[:1])
    np.testing.assert_array_equal(new.status.diverged, old.status.diverged)
    np.testing.assert_array_equal(new.status.diverged_at, old.status.diverged_at)
    np.testing.assert_allclose(new.status.saturated_fraction, old.status.saturated_fraction)
    new_leaves, new_def = jax.tree_util.tree_flatten_with_path(new)
    old_leaves, old_def = jax.tree_util.tree_flatten_with_path(old)
    assert new_def == old_def
    for (path, a), (_, b) in zip(new_leaves, old_leaves):
        name = jax.tree_util.keystr(path)
        assert a.shape == b.shape == (B, len(ref.t)) or a.shape == b.shape == (B,), name
        a, b = np.asarray(a), np.asarray(b)
        if np.issubdtype(a.dtype, np.floating):
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-300, err_msg=name)
        else:
            np.testing.assert_array_equal(a, b, err_msg=name)
    if kind == "pd":  # the unstable gain diverged, the others did not
        assert list(np.asarray(new.status.diverged)) == [False, False, True, False]
    else:
        assert not np.any(np.asarray(new.status.diverged))
    assert np.all(np.isfinite(np.asarray(new.q)))


def test_sweep_layouts_agree():
    """The sweep in both layouts: the same statuses and torques, RMS to rounding (a traced
    joint perturbation is simplified inside the scan's body in the trailing layout)."""
    from fricjax import sweep as sw

    ctrls = {"pd": (pd(), TABLE2_PD), "dob": (dob(), table2_dob(JOINT))}
    kw = dict(seed=5, duration=0.3, progress=False)
    a = sw.run_sweep(ctrls, 8, layout="trailing", **kw)
    b = sw.run_sweep(ctrls, 8, layout="vmap", **kw)
    np.testing.assert_array_equal(a.metrics.status, b.metrics.status)
    for f in ("rms", "max_error", "peak_torque", "chatter", "saturated_fraction"):
        np.testing.assert_allclose(getattr(a.metrics, f), getattr(b.metrics, f), rtol=1e-12)


def test_bad_layout_is_a_clear_error():
    from fricjax import sweep as sw
    from fricjax.errors import ParameterError, SpecError

    joints, ref = _joints(), paper_reference(duration=0.01)
    with pytest.raises(ParameterError, match="layout"):
        simulate_batch(joints, pd(), TABLE2_PD, ref, layout="rows")
    with pytest.raises(SpecError, match="layout"):
        sw.run_sweep({"pd": (pd(), TABLE2_PD)}, 2, layout="rows", progress=False)
