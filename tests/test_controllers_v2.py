"""Controllers v2: feed-forward baselines, the fuzzy feed-forward compensator (fuzzy_ff), its
formats, the batch tuner of the fair comparison v2 and the sweep summary's v2 fields."""

from __future__ import annotations

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats

from fricjax.controllers import (
    TABLE2_PD,
    DOBGains,
    PDGains,
    controller_for,
    controller_from_dict,
    dob,
    dob_gains,
    gains_from_dict,
    gains_to_dict,
    pd,
)
from fricjax.controllers.feedforward import (
    FuzzyFFGains,
    coulomb_level,
    fuzzy_ff,
    fuzzy_ff_gains,
    model_step,
)
from fricjax.controllers.presets import table2_dob
from fricjax.errors import ParameterError
from fricjax.fuzzy import fuzzy_alpha
from fricjax.plant import paper_joint, total_inertia
from fricjax.reference import paper_reference
from fricjax.simulate import Observation, simulate

JOINT = paper_joint()
REF = paper_reference(duration=0.5)


def obs(q=0.0, qd=0.0, q_ref=0.0, qd_ref=0.0, qdd_ref=0.0, t=0.0):
    f = jnp.asarray
    return Observation(f(t), f(1e-3), f(q), f(qd), f(q_ref), f(qd_ref), f(qdd_ref))


# ---------------------------------------------------------------- baselines' feed-forward


def test_presets_unchanged_by_the_new_fields():
    assert TABLE2_PD == PDGains(3.6, 0.21, 0.0, 0.0)
    g = table2_dob(JOINT)
    assert g.ff_viscous == 0.0 and g.ff_inertia == 0.0
    d = gains_to_dict(g)
    assert "order" not in d and gains_from_dict(d) == g


def test_pd_viscous_feed_forward_hand_step():
    o = obs(q=0.1, qd=0.5, q_ref=0.12, qd_ref=0.4, qdd_ref=2.0)
    _, t0, _ = pd().step(PDGains(3.6, 0.21, 0.01), (), o)
    _, t1, _ = pd().step(PDGains(3.6, 0.21, 0.01, 0.02), (), o)
    assert float(t1 - t0) == pytest.approx(0.02 * 0.4)


def test_dob_feed_forward_adds_nominal_inverse_model():
    """The same state and observation: the command differs by exactly f_v qd_ref (the observer
    estimate d_hat at k is the state's, unchanged by the feed-forward)."""
    g = dob_gains(100.0, 0.5, 0.01, 0.02, 5.0, ff_inertia=0.01, delay=1.0)
    gf = g._replace(ff_viscous=0.02)
    o = obs(q=0.01, qd=0.3, q_ref=0.0, qd_ref=0.35, qdd_ref=1.5)
    s = dob(2).init(g, o)._replace(y=jnp.array([0.03, 0.02]))
    _, t0, a0 = dob(2).step(g, s, o)
    _, t1, a1 = dob(2).step(gf, s, o)
    assert float(a0.d_hat) == float(a1.d_hat) == pytest.approx(0.02)
    assert float(t1 - t0) == pytest.approx(0.02 * 0.35)


# ---------------------------------------------------------------- fuzzy_ff


@pytest.fixture(scope="module")
def ffg():
    return fuzzy_ff_gains(JOINT, k_p=100.0, k_d=0.5, cutoff=5.0, theta=0.85)


def test_model_step_matches_fine_euler(ffg):
    """The exact-exponential period update of z' = alpha(v) z + v against 20000 explicit Euler
    sub-steps of the same ODE (v held), over a velocity sweep through the stiff outer nodes."""
    fz = ffg.fuzzy
    for v in (-0.4, -0.05, -0.004, 0.0, 0.003, 0.02, 0.3):
        for z0 in (0.0, 2e-6, -5e-6):
            z = model_step(fz, jnp.asarray(z0), jnp.asarray(v), 1e-3)
            a = float(fuzzy_alpha(fz, v))
            zz, h = z0, 1e-3 / 20000
            for _ in range(20000):
                zz += h * (a * zz + v)
            assert float(z) == pytest.approx(zz, rel=1e-4, abs=1e-12)


def test_feed_forward_follows_the_reference_not_the_measurement(ffg):
    """F_ff depends on qd_ref only: the same reference with another measured motion gives the
    same feed-forward; its steady state is the fuzzy model's level theta sigma0 z + d0 v."""
    c = fuzzy_ff(2)
    v = 0.3
    s = c.init(ffg, obs())
    sa = sb = s
    for k in range(400):
        sa, _, aa = c.step(ffg, sa, obs(q=0.0, qd=0.0, qd_ref=v, t=k * 1e-3))
        sb, _, ab = c.step(ffg, sb, obs(q=1e-3 * k, qd=v + 0.1, qd_ref=v, t=k * 1e-3))
        assert float(aa.f_ff) == float(ab.f_ff)
    fz = ffg.fuzzy
    level = -fz.sigma0 * v / float(fuzzy_alpha(fz, v))
    assert float(aa.f_ff) == pytest.approx(0.85 * level + fz.d0 * v, rel=1e-9)


def test_residual_dob_reduces_to_dob_without_model(ffg):
    """With the model off (theta = 0, d0 = 0) fuzzy_ff is exactly dob() with f_v = 0: the same
    torque over a closed-loop run (an independent implementation of the observer)."""
    off = ffg._replace(theta=0.0, fuzzy=ffg.fuzzy._replace(d0=0.0))
    ref = DOBGains(off.k_p, off.k_d, off.inertia, 0.0, off.cutoff, off.ff_inertia, off.delay)
    a = simulate(JOINT, fuzzy_ff(2), off, REF)
    b = simulate(JOINT, dob(2), ref, REF)
    np.testing.assert_allclose(a.tau_cmd, b.tau_cmd, rtol=1e-10, atol=1e-13)


def test_feed_forward_subtracted_inside_the_observer(ffg):
    """The observer estimates F - F_ff: on the nominal joint the total compensation F_ff + d_hat
    follows the true friction closer than F_ff alone, and d_hat is small against F_ff."""
    tr = simulate(JOINT, fuzzy_ff(2), ffg, REF)
    m = np.asarray(tr.t) >= 0.5
    f = np.asarray(tr.friction)[m]
    tot = np.asarray(tr.aux.friction_hat)[m]
    ff = np.asarray(tr.aux.f_ff)[m]
    assert np.sqrt(np.mean((tot - f) ** 2)) < np.sqrt(np.mean((ff - f) ** 2))
    assert np.sqrt(np.mean(np.asarray(tr.aux.d_hat)[m] ** 2)) < 0.5 * np.sqrt(np.mean(ff**2))


def test_adaptation_moves_theta_towards_the_joint_and_stays_bounded(ffg):
    """On a joint with 30 % more (less) Coulomb/static friction than the model, the adapted
    theta rises (falls) from 1; it stays inside [theta_min, theta_max]; gamma = 0 keeps it."""
    from fricjax.sweep import nominal_value, perturb

    ref = paper_reference(duration=3.0)
    g = ffg._replace(theta=1.0, gamma=5000.0, theta_min=0.5, theta_max=1.6)
    ends = {}
    for s in (0.7, 1.3):
        j = perturb(
            JOINT,
            {n: s * nominal_value(JOINT, n) for n in ("coulomb", "static")},
        )
        th = np.asarray(simulate(j, fuzzy_ff(2), g, ref).aux.theta)
        assert th.min() >= 0.5 - 1e-12 and th.max() <= 1.6 + 1e-12
        ends[s] = th[-1]
    assert ends[1.3] > 1.05 and ends[0.7] < 0.95
    fixed = simulate(JOINT, fuzzy_ff(2), g._replace(gamma=0.0), ref)
    assert np.all(np.asarray(fixed.aux.theta) == 1.0)


def test_fuzzy_ff_hand_step(ffg):
    g = ffg._replace(delay=1.0, lead=0.002)
    c = fuzzy_ff(2)
    s = c.init(g, obs())._replace(
        z=jnp.asarray(3e-6),
        y=jnp.array([0.01, 0.02]),
        tau1=jnp.asarray(0.3),
        tau2=jnp.asarray(0.2),
        f1=jnp.asarray(0.05),
        f2=jnp.asarray(0.04),
        vlp=jnp.asarray(0.1),
    )
    o = obs(q=0.001, qd=0.12, q_ref=0.0, qd_ref=0.1, qdd_ref=0.5)
    s2, tau, aux = c.step(g, s, o)
    fz = g.fuzzy
    vff = 0.1 + 0.002 * 0.5
    f_ff = 0.85 * fz.sigma0 * 3e-6 + fz.d0 * vff
    pd_part = -100.0 * 0.001 - 0.5 * 0.02 + g.ff_inertia * 0.5
    assert float(aux.f_ff) == pytest.approx(f_ff)
    assert float(tau) == pytest.approx(pd_part + f_ff + 0.02)
    wc = 2 * math.pi * 5.0
    b = math.exp(-wc * 1e-3)
    x1 = (0.2 - 0.04) - g.inertia * wc * (0.12 - 0.1)
    np.testing.assert_allclose(s2.y, [b * 0.01 + (1 - b) * x1, b * 0.02 + (1 - b) * 0.01])
    assert float(s2.f1) == pytest.approx(f_ff) and float(s2.f2) == pytest.approx(0.05)


def test_fuzzy_ff_identified_model_and_any_nodes():
    """Any node set; a FuzzyParams (e.g. identified) is used as is, alpha_i untouched."""
    from fricjax.fuzzy import fuzzy_from_stribeck

    fz = fuzzy_from_stribeck(JOINT.friction.stribeck, (-0.3, -0.02, 0.0, 0.02, 0.3), 1e4)
    g = fuzzy_ff_gains(fz, inertia=0.01, k_p=50.0, k_d=0.3, cutoff=5.0)
    assert np.array_equal(np.asarray(g.fuzzy.alpha), np.asarray(fz.alpha))
    assert g.f_scale == pytest.approx(coulomb_level(fz))
    tr = simulate(JOINT, controller_for(g), g, REF)
    assert not bool(tr.status.diverged)


def test_fuzzy_ff_formats_roundtrip_and_errors(ffg):
    g = ffg._replace(gamma=10.0, theta_min=0.2)
    d = gains_to_dict(g, order=3)
    assert d["kind"] == "fuzzy_ff" and d["order"] == 3
    d2 = json.loads(json.dumps(d))
    c, g2 = controller_from_dict(d2)
    assert c is fuzzy_ff(3)
    assert isinstance(g2, FuzzyFFGains) and gains_to_dict(g2, order=3) == d
    with pytest.raises(ParameterError, match="cutoff"):
        gains_from_dict({**d, "cutoff": 600.0})
    with pytest.raises(ParameterError, match="gamma"):
        gains_from_dict({**d, "gamma": -1.0})
    with pytest.raises(ParameterError, match="gains.theta"):
        gains_from_dict({k: v for k, v in d.items() if k != "theta"})
    with pytest.raises(ParameterError, match="gains.order"):
        controller_from_dict({**d, "order": 0})
    with pytest.raises(ParameterError, match="theta_min"):
        fuzzy_ff_gains(JOINT, theta_min=2.0, theta_max=1.0)
    with pytest.raises(ParameterError, match="inertia"):
        fuzzy_ff_gains(g.fuzzy)


def test_fuzzy_ff_grad_through_theta_matches_finite_difference(ffg):
    """On the joint without encoder quantization (the loss is then smooth in theta)."""
    from fricjax.sensor import Sensor
    from fricjax.simulate import rms_error

    ref = paper_reference(duration=0.3)
    joint = JOINT._replace(sensor=Sensor(math.inf, JOINT.sensor.velocity_cutoff))

    def loss(theta):
        return rms_error(simulate(joint, fuzzy_ff(2), ffg._replace(theta=theta), ref))

    g = float(jax.grad(loss)(0.85))
    h = 1e-5
    fd = (float(loss(0.85 + h)) - float(loss(0.85 - h))) / (2 * h)
    assert g == pytest.approx(fd, rel=1e-4, abs=1e-12)


# ---------------------------------------------------------------- the fair comparison's data


def test_shipped_v2_gains_load_and_cover_every_controller():
    from fricjax.compare import load_v2

    d = load_v2()
    for name in ("pd", "dob", "proposed", "fuzzy_ff", "fuzzy_ff_adaptive"):
        e = d["controllers"][name]
        for mode in ("nominal", "robust"):
            c, g = e[mode]
            assert c is controller_for(g, dob_order=e["order"] or 2)
    s = d["settings"]
    assert s["train_seed"] != s["heldout_seed"] and s["n_train"] >= 2


# ---------------------------------------------------------------- sweep summary v2 fields


def test_summary_p_beats_dob_and_chatter_over_bound():
    from fricjax import sweep as sw

    rng = np.random.default_rng(0)
    n = 20
    rms = rng.uniform(1e-5, 1e-4, (n, 3))
    rms[3, 2] = np.inf  # a diverged run never wins
    ch = rng.uniform(0.001, 0.003, (n, 3))
    ch[3, 2] = np.inf
    z = np.zeros((n, 3))
    m = sw.RunMetrics(rms, rms, z, ch, z, np.zeros((n, 3), np.int64))
    res = sw.SweepResult(("a", "dob", "b"), ("inertia",), rng.uniform(size=(n, 1)), m, 0, {}, {})
    s = sw.summarize(res, chatter_bound=0.002)
    assert s["chatter_bound"] == 0.002
    for k, name in enumerate(res.controllers):
        assert s["controllers"][name]["chatter_over_bound"] == pytest.approx(
            np.mean(ch[:, k] > 0.002)
        )
    assert set(s["p_beats_dob"]) == {"a", "b"}
    assert s["p_beats_dob"]["b"] == pytest.approx(np.mean(rms[:, 2] < rms[:, 1]))
    # the interval is Wilson's score interval (scipy's, independent of fricjax's formula)
    wins_a = int(np.sum(rms[:, 0] < rms[:, 1]))
    ref = stats.binomtest(wins_a, n).proportion_ci(0.95, method="wilson")
    np.testing.assert_allclose(s["p_beats_dob_ci95"]["a"], [ref.low, ref.high], rtol=1e-9)


def test_sweep_cli_reads_a_controllers_block(ffg):
    from fricjax.app.sweep_cli import controllers_from_json

    d = {
        "controllers": {
            "pd": gains_to_dict(TABLE2_PD._replace(ff_inertia=0.01, ff_viscous=0.02)),
            "dob": gains_to_dict(
                dob_gains(100.0, 0.5, total_inertia(JOINT), 0.02, 5.0, delay=1.0), order=1
            ),
            "fuzzy_ff": gains_to_dict(ffg, order=2),
        }
    }
    got = controllers_from_json(json.loads(json.dumps(d)))
    assert list(got) == ["pd", "dob", "fuzzy_ff"]
    assert got["dob"][0] is dob(1) and got["fuzzy_ff"][0] is fuzzy_ff(2)
    assert got["pd"][1].ff_viscous == 0.02


@pytest.mark.slow
def test_demo_tuned_step_writes_controllers_json_that_sweep_reads(tmp_path):
    """The demo's tuned step: one rms.<name>_tuned per controller (median over the noise
    seeds), and a controllers.json that `fricjax sweep` reads back to the same gains."""
    from fricjax.app.demo import TUNED_V2, Context, step_tuned
    from fricjax.app.sweep_cli import controllers_from_json
    from fricjax.compare import load_v2

    ctx = Context(tmp_path, False, None)
    step_tuned(ctx)
    v2 = ctx.results["tuned_v2"]["controllers"]
    for name in TUNED_V2:
        r = v2[name]["robust"]
        assert ctx.results["rms"][f"{name}_tuned"] == pytest.approx(np.median(r["rms"]))
        assert len(r["rms"]) == len(ctx.results["tuned_v2"]["settings"]["score_seeds"]) >= 3
    got = controllers_from_json(json.loads((tmp_path / "controllers.json").read_text()))
    shipped = load_v2()["controllers"]
    assert list(got) == list(TUNED_V2)
    for name, (c, g) in got.items():
        c0, g0 = shipped[name]["robust"]
        assert c is c0 and gains_to_dict(g) == gains_to_dict(g0)
