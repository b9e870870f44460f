"""Tests of the gradient tuner (fricjax.tune.tuner): gradients vs finite differences, the LMI
certificate of every accepted iterate, restoration of an infeasible start, checkpoints and
resume, bad input. Short trajectories (2 s) so one compiled objective serves several tests."""

import json
import math

import jax.numpy as jnp
import numpy as np
import pytest
from fricjax.tune.tuner import (
    Certificate,
    Certifier,
    Param,
    TuneSettings,
    build_problem,
    closed_loop_vertices,
    concrete_gains,
    layout,
    pack,
    run_problem,
    tuned_to_json,
    unpack,
)

from fricjax.controllers import table2_proposed
from fricjax.design.lmi import verify
from fricjax.errors import CheckpointError, ParameterError, SpecError
from fricjax.plant import paper_joint
from fricjax.reference import paper_reference
from fricjax.sensor import Sensor


@pytest.fixture(scope="module")
def ref():
    return paper_reference(duration=1.5)


@pytest.fixture(scope="module")
def problem(ref):
    return build_problem(reference=ref, settings=TuneSettings(steps=4), certificate="continuous")


def test_layout_roundtrip():
    g = table2_proposed(paper_joint())
    lay = layout(g, [Param("l", "linear"), Param("k_p", "log"), Param("kappa_prime", "log")])
    # kappa' is 0 outside the presliding band: those entries are not parameters
    assert lay.names[-3:] == ("kappa_prime[2]", "kappa_prime[3]", "kappa_prime[4]")
    x = pack(g, lay)
    g2 = unpack(g, lay, jnp.asarray(x))
    np.testing.assert_array_equal(np.asarray(g2.l), np.asarray(g.l))
    assert float(g2.k_p) == pytest.approx(g.k_p, rel=1e-15)
    x = x.copy()
    x[len(g.l)] = math.log(2.0)
    assert float(concrete_gains(g, lay, x).k_p) == pytest.approx(2 * g.k_p, rel=1e-14)


def test_layout_errors():
    g = table2_proposed(paper_joint())
    with pytest.raises(SpecError, match="nodes"):
        layout(g, [Param("nodes", "linear")])
    with pytest.raises(SpecError, match="linear"):
        layout(g, [Param("l", "log")])  # l is signed: a log transform is refused
    with pytest.raises(SpecError, match="one of \\('linear', 'log', 'abs'\\)"):
        layout(g, [Param("k_p", "exp")])


@pytest.mark.slow  # its own compiled objective (~5-20 s of compile on 2 cores)
def test_gradient_vs_finite_differences(ref):
    """Forward-mode gradient of the objective against central differences, on an ideal-encoder
    joint without noise (the quantizer's gradient is straight-through, so with quantization
    on the objective is piecewise constant at the scale of a count)."""
    joint = paper_joint(sensor=Sensor(math.inf, 200.0), torque_noise=0.0)
    prob = build_problem(joint, reference=ref, certificate=None)
    x0 = prob.x_starts[:1]
    c, g, *_ = prob.objective.value_and_grad(jnp.asarray(x0))
    g = np.asarray(g)[0]
    assert np.all(np.isfinite(g)) and np.any(g != 0)
    h = 1e-5
    for p in (3, 5, 7, 9):  # l[3], l[5], k_p, k_z
        e = np.zeros_like(x0)
        e[0, p] = h
        cp = float(prob.objective.value(jnp.asarray(x0 + e))[0][0])
        cm = float(prob.objective.value(jnp.asarray(x0 - e))[0][0])
        fd = (cp - cm) / (2 * h)
        assert fd == pytest.approx(g[p], rel=2e-3, abs=1e-9), prob.layout.names[p]


def test_accepted_iterates_certified_and_cost_decreases(problem):
    res = run_problem(problem)
    assert len(res.history) >= 2
    assert all(h["feasible"] and h["verified"] for h in res.history)
    # the accept rule only admits decreasing costs, so the history's decrease proves nothing:
    # re-evaluate the objective at the start and at the returned coordinates, from scratch
    c_start = float(problem.objective.value(jnp.asarray(problem.x_starts[:1]))[0][0])
    c_final = float(problem.objective.value(jnp.asarray(res.x[None]))[0][0])
    assert c_start == pytest.approx(res.cost_initial, rel=1e-9)
    assert c_final == pytest.approx(res.cost_final, rel=1e-9)
    assert c_final < c_start and not np.allclose(res.x, problem.x_starts[0])
    assert res.rms_final < res.rms_initial
    # independent re-check of the final gains' certificate from scratch
    cert = problem.certifier[0].certifier  # the continuous LMI certificate of the joint
    V = closed_loop_vertices(res.gains, cert.inertia, cert.cert)
    r = cert.checker.check(V)
    assert r.verified and verify(r, V).ok
    P = r.P
    assert np.linalg.eigvalsh(P)[0] > 0
    # tuned.json holds the gains in the controller_from_json format
    from fricjax.design.synthesize import controller_from_json

    d = json.loads(json.dumps(tuned_to_json(res, problem)))
    g = controller_from_json(d)
    np.testing.assert_allclose(np.asarray(g.l), np.asarray(res.gains.l), rtol=1e-15)
    assert d["rms_final"] == res.rms_final and len(d["history"]) == len(res.history)
    assert {"rms", "gamma", "feasible"} <= set(d["history"][0])


def test_default_certificate_is_the_sampled_loop(problem, ref):
    """The default certificate is the sampled-loop check over the +-20 % box; an uncertified
    start (Table II: its frozen v = 0 loop is unstable at 1 kHz) is restored by re-synthesizing
    (k_p, k_d), and every accepted iterate's vertices, rebuilt from scratch, have spectral
    radius < 1."""
    from fricjax.tune.tuner import SampledCertificate

    from fricjax.design.sampled_certificate import _CACHE
    from fricjax.design.sampled_model import KINDS, default_box
    from fricjax.design.sampled_vertices import _PLANTS, build_vertices, spectral_radii

    prob = build_problem(reference=ref, settings=TuneSettings(steps=2))
    cert = prob.certifier[0]
    assert isinstance(cert, SampledCertificate) and prob.description["certificate"][0]["box"] == (
        default_box()
    )
    assert sorted(cert.excluded) == [-0.01, 0.01]  # named once, from the start
    assert not cert([prob.start])[0].feasible
    # the search itself on the compiled objective of `problem` (same joint, reference, layout)
    res = run_problem(problem._replace(certifier=[cert]))
    assert "outside the certified set" in res.stopped and "k_p" in res.stopped
    assert len(res.history) >= 2 and all(h["certified"] for h in res.history)
    assert res.rms_final < res.rms_initial
    _CACHE.clear(), _PLANTS.clear()
    nodes = [v for v in cert.nodes]
    for h in res.history:
        g = concrete_gains(problem.start, problem.layout, np.asarray(h["x"]))
        vs = build_vertices("proposed", g, paper_joint(), default_box(), nodes=nodes)
        rho = spectral_radii(vs, KINDS["proposed"].to_K(g))
        assert rho.shape == (517,) and np.max(rho) < 1.0
        assert h["margin"] == pytest.approx(1.0 - np.max(rho), rel=1e-9)


def test_resume_matches_uninterrupted(problem, tmp_path):
    full = run_problem(problem)
    ck = tmp_path / "ck.json"
    part = run_problem(problem, checkpoint=ck, stop_after=2)
    assert part.stopped.startswith("interrupted")
    rest = run_problem(problem, checkpoint=ck, resume=True)
    np.testing.assert_array_equal(rest.x, full.x)  # bitwise
    assert rest.rms_final == full.rms_final
    assert [h["x"] for h in rest.history] == [h["x"] for h in full.history]


def test_resume_refuses_other_problem(problem, ref, tmp_path):
    ck = tmp_path / "ck.json"
    run_problem(problem, checkpoint=ck, stop_after=1)
    other = build_problem(reference=ref, settings=TuneSettings(steps=4, radius=0.25))
    with pytest.raises(CheckpointError, match="another problem|this problem"):
        run_problem(other, checkpoint=ck, resume=True)
    with pytest.raises(CheckpointError, match="existing checkpoint"):
        run_problem(problem, checkpoint=tmp_path / "none.json", resume=True)


@pytest.mark.slow  # ~150 restoration steps with an LMI check each (~13 s)
def test_infeasible_start_is_restored():
    """With a stiffness mismatch box of 1% sigma0, Table II's gains are not quadratically stable
    at the v = 0 node (the observer's integral action cancels k_p; docs/tune.md): the start is
    reported and moved to a certified point."""
    g = table2_proposed(paper_joint())
    cert = Certificate(dsigma0=100.0, dd0=0.01, gamma=100.0)
    c = Certifier(g, 0.01, cert)
    assert not c.check_many([g])[0].feasible
    from fricjax.tune.tuner import DEFAULT_PARAMS, restore

    lay = layout(g, DEFAULT_PARAMS[type(g)])
    x, k, st, reason = restore(c, g, lay, pack(g, lay))
    assert x is not None, reason
    assert st.feasible and st.verified and k > 0
    gx = concrete_gains(g, lay, x)
    V = closed_loop_vertices(gx, 0.01, cert)
    assert np.max(np.linalg.eigvals(V.A).real) < 0


def test_nan_gradient_stops_with_parameter_name(problem):
    from fricjax.tune.tuner import _check_grad

    g = np.zeros((1, len(problem.layout.names)))
    g[0, 3] = np.nan
    with pytest.raises(ParameterError, match=r"step 7.*l\[3\]"):
        _check_grad(g, problem.layout, 7)


def test_cli_bad_checkpoint(tmp_path, capsys):
    from fricjax.app.cli import main

    ck = tmp_path / "x.json"
    ck.write_text(json.dumps({"problem": "0" * 64}))
    rc = main(
        [
            "tune",
            "--method",
            "trust-region",
            "--out",
            str(tmp_path / "t.json"),
            "--duration",
            "1.5",
            "--steps",
            "1",
            "--checkpoint",
            str(ck),
            "--resume",
            "--no-progress",
        ]
    )
    assert rc == 2
    assert "checkpoint" in capsys.readouterr().err
