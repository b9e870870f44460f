"""Issue 27, item 1's second half: the identified position-dependent load fed forward by every
controller kind (fricjax.controllers.load_ff), in the sampled model's vertices, in the sweep, and
measured on a MuJoCo gravity joint of our own (tests/oracles.py: m g l = 3.2 N m, J 0.15 kg m^2,
the encoder's zero 0.6 rad below the horizontal, Coulomb 0.25, viscous 0.1, 20 Hz PD, 2^17
counts/rev; the identify test's link is m g l 2.0, J 0.08).
"""

from __future__ import annotations

import math

import jax
import jax.flatten_util
import jax.numpy as jnp
import numpy as np
import pytest

from fricjax.controllers import TABLE2_PD, controller_for, gains_from_dict, gains_to_dict
from fricjax.controllers.feedforward import fuzzy_ff_gains
from fricjax.controllers.load_ff import NO_LOAD, load_of, with_load
from fricjax.controllers.presets import table2_dob, table2_proposed
from fricjax.errors import ParameterError
from fricjax.plant import PositionLoad, paper_joint
from fricjax.simulate import Observation

MGL, Q0 = 1.7, -0.45
#: m g l sin(q + q0) as identify stores it: sin_1 = m g l cos q0, cos_1 = m g l sin q0.
GRAVITY = PositionLoad((MGL * math.cos(Q0),), (MGL * math.sin(Q0),))
JOINT = paper_joint()


def _kinds():
    return {
        "pd": TABLE2_PD._replace(ff_inertia=0.01),
        "dob": table2_dob(JOINT, ff_inertia=0.01),
        "proposed": table2_proposed(JOINT, ff_inertia=0.01),
        "fuzzy_ff": fuzzy_ff_gains(JOINT, delay=1.0),
    }


def _observations(n=400, seed=3):
    rng = np.random.default_rng(seed)
    t = 1e-3 * np.arange(n)
    q_ref = 1.2 * np.sin(2 * np.pi * 0.7 * t)
    q = q_ref + 1e-3 * rng.standard_normal(n)
    cols = (t, np.full(n, 1e-3), q, np.gradient(q, t), q_ref, np.gradient(q_ref, t), 0 * t)
    return Observation(*(jnp.asarray(c) for c in cols))


def _efforts(gains, obs):
    c = controller_for(gains)

    def body(s, o):
        s, tau, _ = c.step(gains, s, o)
        return s, tau

    first = jax.tree_util.tree_map(lambda x: x[0], obs)
    return np.asarray(jax.lax.scan(body, c.init(gains, first), obs)[1])


@pytest.mark.parametrize("kind", ["pd", "dob", "proposed", "fuzzy_ff"])
def test_load_feedforward_is_m_g_l_sin_at_the_measured_position(kind):
    """Every kind adds exactly m g l sin(q_meas + q0) to its command (analytic), and nothing
    else changes: an observer pairs the motion with the command less the feed-forward, so the
    difference stays the load at every sample, not only the first."""
    g = _kinds()[kind]
    obs = _observations()
    diff = _efforts(with_load(g, GRAVITY), obs) - _efforts(g, obs)
    expected = MGL * np.sin(np.asarray(obs.q) + Q0)
    np.testing.assert_allclose(diff, expected, rtol=0, atol=1e-12 * MGL)
    assert load_of(with_load(g, GRAVITY)) == GRAVITY and load_of(g) == NO_LOAD


@pytest.mark.parametrize("kind", ["pd", "dob", "proposed", "fuzzy_ff"])
def test_load_feedforward_json_round_trip_and_checks(kind):
    from fricjax import formats

    g = with_load(_kinds()[kind], PositionLoad((0.4, -0.05), (0.1, 0.02)))
    d = gains_to_dict(g)
    assert d["ff_load"] == {"sin": [0.4, -0.05], "cos": [0.1, 0.02]}
    formats.check("gains", d, "gains")
    back = gains_from_dict(d)
    assert load_of(back) == load_of(g)
    # zero = no load: not written, read back as none
    d0 = gains_to_dict(_kinds()[kind])
    assert "ff_load" not in d0 and load_of(gains_from_dict(d0)) == NO_LOAD
    bad = dict(d, ff_load={"sin": [0.4], "cos": [0.1, 0.2]})
    with pytest.raises(ParameterError, match="ff_load") as e:
        gains_from_dict(bad)
    assert "\n" not in str(e.value)
    with pytest.raises(Exception, match="ff_load"):
        formats.check("gains", dict(d, ff_load={"sin": [1.0], "cos": ["x"]}), "gains")


def test_presets_on_an_identified_joint_feed_its_load_forward():
    """Every preset made for a params file with a load (runner's presets, synthesize/tune's
    design template, the sweep's baselines) carries that load; without one, none."""
    from fricjax.app.drive_cli import builtin_spec
    from fricjax.app.user_joint import design_template, scaled_baselines
    from fricjax.design.synthesize import params_from_json
    from fricjax.params import joint_from_params
    from fricjax.runner import presets_from_params

    params = _params_with_load()
    pre = presets_from_params(params)
    assert set(pre) >= {"pd", "dob", "proposed", "fuzzy_ff"}
    assert all(load_of(g) == GRAVITY for g in pre.values())
    joint = joint_from_params(params, builtin_spec())
    fuzzy = params_from_json(params)[0]
    for kind in ("pd", "dob", "proposed", "fuzzy_ff"):
        assert load_of(design_template(kind, joint, fuzzy)) == GRAVITY, kind
    assert all(load_of(g) == GRAVITY for _, g in scaled_baselines(joint)[0].values())
    params.pop("load")
    assert all(load_of(g) == NO_LOAD for g in presets_from_params(params).values())


def test_sampled_vertices_without_a_load_are_unchanged_by_a_load_entry():
    """A joint without a load: the box's "load" is dropped, the vertices are those without it
    (no position, one nominal corner per node)."""
    from fricjax.design.sampled_model import default_box
    from fricjax.design.sampled_vertices import build_vertices

    j = paper_joint()
    box = {"inertia": 0.2, "coulomb": 0.2}
    a = build_vertices("pd", TABLE2_PD, j, box, nodes=(0.0, 0.1))
    b = build_vertices("pd", TABLE2_PD, j, {**box, "load": 0.2}, nodes=(0.0, 0.1))
    assert np.array_equal(a.A, b.A) and a.corner == b.corner
    assert all("load_q" not in c for c in a.corner) and a.nominal.sum() == 2
    assert "load" not in default_box(joint=j) and "load" in default_box(joint=_gravity_joint())


def _gravity_joint(mgl=0.5, q0=0.3):
    return paper_joint(ripple_amplitude=0.0)._replace(
        load=PositionLoad((mgl * math.cos(q0),), (mgl * math.sin(q0),))
    )


def test_vertices_hold_the_residual_load_stiffness():
    """On a gravity joint every corner is taken at both positions where the load's stiffness is
    extreme (+-m g l): the plant's stiffness s m g l cos(q + q0) over the box's load factor s,
    the feed-forward's own at the measured position, so the residual is what a loop sees."""
    from fricjax.design.sampled_model import load_positions
    from fricjax.design.sampled_vertices import build_vertices

    j = _gravity_joint()
    qs = load_positions(j.load)
    np.testing.assert_allclose([0.5 * math.cos(q + 0.3) for q in qs], [0.5, -0.5], atol=1e-12)
    ff = with_load(TABLE2_PD, j.load)
    vs = build_vertices("pd", ff, j, {"load": 0.2}, nodes=(0.1,))
    assert sorted({c["load_q"] for c in vs.corner}) == sorted(qs)
    assert sorted({c["load"] for c in vs.corner}) == [0.8, 1.0, 1.2]
    assert vs.nominal.sum() == 2  # the nominal corner at each position
    without = build_vertices("pd", TABLE2_PD, j, {"load": 0.2}, nodes=(0.1,))
    assert not np.allclose(vs.A, without.A)  # the feed-forward's stiffness is in the loop


def _period_jacobian(j, ctrl, gains, v, qp, substeps, dt=1e-3):
    """jax.jacfwd of one simulated period at position ``qp`` moving at ``v``."""
    from fricjax.design.sampled_model import friction_linear, period_map
    from fricjax.friction import steady_state
    from fricjax.plant import PlantState

    fl = friction_linear(j.friction, v, dt, quasi_static=False)
    z0 = v / fl.r if fl.r > 0 else 0.0
    F = float(steady_state(j.friction, v))
    obs0 = Observation(0.0, jnp.asarray(dt), qp, v, qp, v, 0.0)
    carry = (PlantState(qp, v, z0, qp, v), qp - v * dt, v, F, F, ctrl.init(gains, obs0))
    carry = jax.tree_util.tree_map(lambda x: jnp.asarray(x, float), carry)
    flat, unflat = jax.flatten_util.ravel_pytree(carry)
    step = period_map(j, ctrl, gains, dt=dt, substeps=substeps)
    row = tuple(jnp.asarray(x, float) for x in (0.0, qp, v, 0.0, 0.0, 0.0))

    def f(x):
        return jax.flatten_util.ravel_pytree(step(unflat(x), row)[0])[0]

    return np.asarray(jax.jacfwd(f)(flat))


@pytest.mark.slow
def test_load_linearization_equals_jacfwd_of_the_simulated_period():
    """The sampled model with the load linearized at a position (the plant's stiffness and the
    feed-forward's, here 0.8 of the load: a residual) against jax.jacfwd of the simulator's
    period there: equal to the simulator's integration error (160 sub-steps), and 20x closer
    than the model without the load's linearization."""
    from fricjax.controllers.load_ff import load_gain
    from fricjax.design.sampled_model import (
        KINDS,
        load_positions,
        plant_discrete,
        sampled_model,
    )
    from fricjax.design.sampled_vertices import controller_lti

    names = ["q", "qd", "z", "q_link", "qd_link", "q_prev", "vf_prev", "tau_prev", "tau_m"]
    j = _gravity_joint()
    ff = PositionLoad(tuple(0.8 * x for x in j.load.sin), tuple(0.8 * x for x in j.load.cos))
    g = with_load(TABLE2_PD, ff)
    K = KINDS["pd"].to_K(g)
    for qp in load_positions(j.load):
        for v in (0.0, 0.05):
            kw = dict(quasi_static=False, encoder_noise=False)
            lti = controller_lti("pd", g, v, 1e-3, load_gain=load_gain(ff, qp))
            pl = plant_discrete([j], v, 1e-3, False, positions=[qp])[0]
            m = sampled_model(j, lti, v, 1e-3, plant=pl, **kw)
            m0 = sampled_model(j, controller_lti("pd", g, v, 1e-3), v, 1e-3, **kw)
            idx = [m.names.index(nm) for nm in names]
            M, M0 = (x.closed(K)[np.ix_(idx, idx)] for x in (m, m0))
            jac = _period_jacobian(j, controller_for(g), g, v, qp, 160)
            err = np.abs(jac - M).max() / np.abs(M).max()
            err0 = np.abs(jac - M0).max() / np.abs(M).max()
            assert err < 5e-6 and err0 > 20 * err, (qp, v, err, err0)  # 3.6e-6 vs 5.6e-4


def test_sweep_perturbs_the_load_and_the_identified_spec_draws_it():
    from fricjax.sweep import identified_spec
    from fricjax.sweep.sampling import load_magnitude, nominal_value, perturb

    j = _gravity_joint(mgl=0.5)
    assert nominal_value(j, "load") == pytest.approx(0.5, rel=1e-12)
    p = perturb(j, {"load": 0.6})
    np.testing.assert_allclose(np.asarray(p.load.sin) / np.asarray(j.load.sin), 1.2)
    np.testing.assert_allclose(np.asarray(p.load.cos) / np.asarray(j.load.cos), 1.2)
    assert load_magnitude(p.load) == pytest.approx(0.6)
    params = _params_with_load()
    spec = identified_spec(params)
    assert spec.parameters["load"].b == pytest.approx(0.2)
    params.pop("load")
    assert "load" not in identified_spec(params).parameters


def _params_with_load():
    """A minimal params dict (tests/examples.py) with a gravity load block."""
    from examples import params_dict

    p = params_dict()
    p["load"] = {
        "model": "gravity",
        "order": 1,
        "sin": list(GRAVITY.sin),
        "cos": list(GRAVITY.cos),
        "mgl": MGL,
        "q0": Q0,
    }
    return p


# ---------------------------------------------------------------- a MuJoCo gravity joint

#: Our own gravity link (tests/oracles.gravity_log): other mass, length, zero and friction than
#: tests/test_identify_load.py's, logged under a 20 Hz PD at 1 kHz without a delay.
LINK = dict(mgl=3.2, inertia=0.15, q0=-0.6, fc=0.25, fv=0.1, bandwidth=20.0, counts=2**17, seed=11)


def _heldout(ctrl_json, n, base=None):
    """Median held-out RMS [rad] of a controller file's gains (or the sweep's scaled baseline
    ``base``) with and without its load feed-forward, on ``n`` joints of the identified spec
    (the load's magnitude drawn too)."""
    import json
    from types import SimpleNamespace

    from fricjax.app.drive_cli import resolve_drive
    from fricjax.app.user_joint import scaled_baselines
    from fricjax.design.synthesize import controller_from_json
    from fricjax.params import joint_from_params
    from fricjax.sweep import identified_spec, run_sweep

    d = json.loads(ctrl_json.read_text())
    plant = d["plant"]
    joint = joint_from_params(plant, resolve_drive(SimpleNamespace(drive=None), plant)[0])
    g = controller_from_json(d) if base is None else scaled_baselines(joint)[0][base][1]
    assert load_of(g) == joint.load  # preset from params.json's load
    ctrls = {"ff": (controller_for(g), g), "none": (controller_for(g), with_load(g, None))}
    spec = identified_spec(plant)
    assert "load" in spec.parameters
    res = run_sweep(ctrls, n, spec, joint=joint, duration=10.0, progress=False)
    rms = np.asarray(res.metrics.rms)
    return g, float(np.median(rms[:, 0])), float(np.median(rms[:, 1]))


@pytest.mark.slow
def test_mujoco_gravity_joint_identify_synthesize_sweep_with_the_load_fed_forward(tmp_path):
    """identify -> synthesize --kind pd -> sweep on the MuJoCo link: the synthesized PD carries
    the identified gravity (within 3 % of m g l of MuJoCo's own gravity torque) as feed-forward,
    and on held-out joints (load +-20 % too) it is at least 2x better with it than without
    (6.3x measured, 32 joints); the DOB's observer already estimates the slow gravity torque, so
    its feed-forward changes its error by a few percent only (+5 % measured: the loop becomes
    the unloaded joint's), asserted as no more than 15 % worse."""
    import oracles

    from fricjax.app.cli import main
    from fricjax.plant import load_torque

    log, truth = oracles.gravity_log(**LINK)
    np.savez(tmp_path / "g.npz", **log)
    params, drive = tmp_path / "p.json", tmp_path / "drive.json"
    assert main(["identify", str(tmp_path / "g.npz"), "--out", str(params), "--no-progress"]) == 0
    drive.write_text('{"format": "fricjax.drive/1", "delay": 0}')  # the log's servo: none
    pd_json = tmp_path / "pd.json"
    args = ["synthesize", str(params), "--kind", "pd", "--drive", str(drive), "--out"]
    assert main([*args, str(pd_json)]) == 0
    g, ff, none = _heldout(pd_json, 16)
    qs = np.linspace(-1.0, 1.0, 41)
    gt = np.interp(qs, truth["load_q"], truth["load_tau"])
    assert np.max(np.abs(np.asarray(load_torque(load_of(g), qs)) - gt)) < 0.03 * LINK["mgl"]
    print(f"PD held-out median RMS: {ff:.3g} rad with the load feed-forward, {none:.3g} without")
    assert ff * 2 <= none
    _, ff, none = _heldout(pd_json, 16, base="dob")
    print(f"DOB held-out median RMS: {ff:.3g} rad with the load feed-forward, {none:.3g} without")
    assert ff <= 1.15 * none
