"""Tests of the batched, certified Gauss-Newton tuner (fricjax.tune.objective/optimizer): the
trust-region steps against their definition, the model's gradient against finite differences,
several joints each with its own gains in one run (re-simulated independently), a pluggable
certificate, resume, and ``fricjax tune A.json B.json``. PD gains named by field (no tuner
change per controller kind), short trajectories."""

import json
import math

import jax.numpy as jnp
import numpy as np
import pytest
from fricjax.tune.optimizer import check, lm_steps, subspace_groups
from fricjax.tune.tuner import (
    TuneSettings,
    build_problem,
    layout,
    run_batch,
)

from fricjax.controllers import PDGains, table2_proposed
from fricjax.errors import SolverError
from fricjax.plant import paper_joint
from fricjax.reference import paper_reference
from fricjax.sensor import Sensor
from fricjax.simulate import rms_error, simulate


def test_lm_steps_lengths_and_decrease():
    rng = np.random.default_rng(0)
    A = rng.normal(size=(5, 5))
    H = A @ A.T + 0.1 * np.eye(5)
    g = rng.normal(size=5)
    d, radii = lm_steps(g, H, 4.0, 1e-3, 6)
    dN = -np.linalg.solve(H, g)
    np.testing.assert_allclose(radii, 4e-3 * 2.0 ** -np.arange(6))
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), radii, rtol=1e-9)
    for k in range(6):  # every step decreases the quadratic model
        assert g @ d[k] + 0.5 * d[k] @ H @ d[k] < 0
    # a radius beyond the Newton step gives the Newton step itself
    d2, r2 = lm_steps(g, H, 4.0, 10 * np.linalg.norm(dN), 1)
    np.testing.assert_allclose(d2[0], dN, rtol=1e-10)
    # the short steps turn to steepest descent
    assert d[-1] @ -g / (np.linalg.norm(d[-1]) * np.linalg.norm(g)) > 0.99


def test_subspace_groups_and_check_normalization():
    g = table2_proposed(paper_joint())
    lay = layout(g, ["k_p", "k_d", "l"])  # field names only: transforms chosen
    assert [p.transform for p in lay.params] == ["log", "log", "linear"]
    groups = subspace_groups(lay)
    P = len(lay.names)
    assert all(0 < len(S) < P for S in groups) and len(groups) == 6
    c = check(lambda gl: (np.array([True, False]), np.array([0.5, -1.0])), [g, g])
    assert c.ok.tolist() == [True, False] and c.margin.tolist() == [0.5, -1.0]
    assert check(None, [g]).ok.tolist() == [True]


@pytest.fixture(scope="module")
def pd_batch():
    """Two joints (different inertia), each robust over 2 plants, 2 noise seeds, PD gains."""
    ref = paper_reference(duration=1.2)
    j1 = paper_joint()
    j2 = paper_joint(inertia=0.014)
    calls = []

    def certify(gains_list):  # a pluggable certificate: kp <= 40, margin 40 - kp
        calls.append(len(gains_list))
        kp = np.array([g.kp for g in gains_list])
        return kp <= 40.0, 40.0 - kp

    prob = build_problem(
        [j1, j2],
        start=[PDGains(3.6, 0.21), PDGains(5.0, 0.3)],
        params=["kp", "kd"],
        reference=ref,
        plants=2,
        seeds=2,
        certificate=certify,
        settings=TuneSettings(steps=4, candidates=4),
    )
    return prob, ref, calls


def test_batch_joints_each_own_gains_certified(pd_batch):
    prob, ref, calls = pd_batch
    res = run_batch(prob)
    assert len(res) == 2 and calls
    for t, r in enumerate(res):
        assert r.task == t and r.cost_final < r.cost_initial
        assert all(h["task"] == t and h["certified"] for h in r.history)
        assert all(h["margin"] is None or h["margin"] >= 0 for h in r.history[1:])
        assert r.gains.kp <= 40.0
        costs = [h["cost"] for h in r.history]
        assert all(b < a for a, b in zip(costs, costs[1:]))
    assert not np.allclose(res[0].x, res[1].x)
    # independent re-simulation of task 1's result: plant 0 (the joint itself), noise seed 0
    import jax

    from fricjax.controllers import pd

    g = res[1].gains
    key0 = jax.random.fold_in(jax.random.PRNGKey(0), 0)
    tr = simulate(prob.joints[1], pd(), g, ref, key=key0)
    e = prob.objective.evaluate(jnp.asarray(res[1].x[None]), jnp.asarray([1]))
    assert float(np.asarray(e.rms_runs)[0, 0]) == pytest.approx(float(rms_error(tr)), rel=1e-9)


def test_batch_resume_bitwise(pd_batch, tmp_path):
    prob, _, _ = pd_batch
    full = run_batch(prob)
    ck = tmp_path / "ck.json"
    part = run_batch(prob, checkpoint=ck, stop_after=2)
    assert part[0].stopped.startswith("interrupted")
    rest = run_batch(prob, checkpoint=ck, resume=True)
    for a, b in zip(full, rest):
        np.testing.assert_array_equal(a.x, b.x)
        assert [h["x"] for h in a.history] == [h["x"] for h in b.history]


def test_restarts_continue_a_converged_search(pd_batch):
    """With a large min_radius (and only the model's steps) the search converges within a few
    iterations; ``restarts`` starts a converged row again at the initial radius: more runs, a
    cost no higher (the same path up to the first convergence, then only certified
    decreases)."""
    prob, _, _ = pd_batch
    st = prob.settings._replace(steps=40, min_radius=0.1, descent=0, tangent=False, project=0)
    r0 = run_batch(prob._replace(settings=st))
    r2 = run_batch(prob._replace(settings=st._replace(restarts=2)))
    for a, b in zip(r0, r2):
        assert a.stopped.startswith("converged")
        assert b.n_sims > a.n_sims and b.cost_final <= a.cost_final
        assert all(h["certified"] for h in b.history)


def test_a_row_that_did_not_move_does_not_restart(pd_batch):
    """A restart at the same point with the same model would measure the same candidates
    again: a row that converged without an accepted step since its last start is done, with
    restarts left or not (the same runs, the same point); one that moved restarts."""
    prob, _, _ = pd_batch
    starts = {(float(g.kp), float(g.kd)) for g in prob.templates}

    def only_the_starts(gains_list):  # no candidate passes: the rows never move
        return [(float(g.kp), float(g.kd)) in starts for g in gains_list]

    st = prob.settings._replace(steps=40, min_radius=0.1, descent=0, tangent=False, project=0)
    stuck = prob._replace(certifier=[only_the_starts] * 2, settings=st)
    r0 = run_batch(stuck)
    r5 = run_batch(stuck._replace(settings=st._replace(restarts=5)))
    for a, b in zip(r0, r5):
        assert {h["iteration"] for h in a.history} == {0} and a.stopped.startswith("converged")
        assert b.n_sims == a.n_sims and b.stopped.startswith("converged")
        np.testing.assert_array_equal(a.x, b.x)


def test_uncertified_start_without_restore_is_refused(pd_batch):
    prob, _, _ = pd_batch
    bad = prob._replace(certifier=[lambda gl: [False] * len(gl)] * 2)
    with pytest.raises(SolverError, match="outside the certified set"):
        run_batch(bad)


@pytest.mark.slow  # compiles the model with tangents for an ideal-encoder joint (~20-60 s)
def test_model_gradient_and_hessian_vs_finite_differences():
    """The Gauss-Newton model's gradient is the exact gradient (central differences on an
    ideal-encoder, noise-free joint); its Gauss-Newton Hessian is symmetric and finite."""
    ref = paper_reference(duration=1.2)
    joint = paper_joint(sensor=Sensor(math.inf, 200.0), torque_noise=0.0)
    prob = build_problem(
        joint, start=PDGains(3.6, 0.21), params=["kp", "kd"], reference=ref, certificate=None
    )
    x0 = prob.x_starts[:1]
    c, g, *_ = prob.objective.value_and_grad(jnp.asarray(x0))
    g = np.asarray(g)[0]
    h = 1e-5
    for p in range(2):
        e = np.zeros_like(x0)
        e[0, p] = h
        cp = float(prob.objective.value(jnp.asarray(x0 + e))[0][0])
        cm = float(prob.objective.value(jnp.asarray(x0 - e))[0][0])
        assert (cp - cm) / (2 * h) == pytest.approx(g[p], rel=2e-3)
    H = np.asarray(prob.objective.model(jnp.asarray(x0), jnp.zeros(1, int)).hess)[0]
    np.testing.assert_allclose(H, H.T, rtol=1e-10, atol=1e-14)
    assert np.all(np.isfinite(H)) and np.abs(H).max() > 0


@pytest.mark.slow  # two identified joints of the proposed controller, one vmapped run
def test_cli_tunes_several_joints(tmp_path, capsys):
    from examples import params_dict

    from fricjax.app.cli import main

    base = {**params_dict(), "bias": 0.0}
    paths = []
    for name, J in (("a", 0.01), ("b", 0.012)):
        p = tmp_path / f"{name}.json"
        p.write_text(json.dumps({**base, "inertia": J}))
        paths.append(str(p))
    out = tmp_path / "tuned.json"
    # the continuous LMI: on this three-node model no (k_p, k_d) stabilizes every frozen
    # sampled node at once (the sampled certificate refuses it, naming that constraint)
    argv = ["tune", *paths, "--out", str(out), "--duration", "1.0", "--steps", "1"]
    argv += ["--method", "trust-region"]
    rc = main([*argv, "--no-progress", "--certificate", "continuous"])
    assert rc == 0, capsys.readouterr().err
    for n in ("a", "b"):
        d = json.loads((tmp_path / f"tuned-{n}.json").read_text())
        assert d["controller"]["kind"] == "proposed" and d["history"]
        assert all(h["feasible"] and h["verified"] for h in d["history"])
    assert capsys.readouterr().out.count("RMS") == 2
