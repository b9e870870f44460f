"""The sampled-data model is the loop the simulator runs; its synthesis and certificates."""

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import jax
import jax.flatten_util
import jax.numpy as jnp
import numpy as np
import pytest

from fricjax.controllers import TABLE2_PD, dob, pd, proposed, table2_proposed
from fricjax.controllers.presets import table2_dob
from fricjax.design.lmi_sampled import (
    build_vertices,
    certify_sampled,
    controller_lti,
    spectral_radii,
    synthesize_search,
)
from fricjax.design.sampled_model import (
    KINDS,
    friction_linear,
    period_map,
    sampled_model,
    scale_joint,
)
from fricjax.friction import steady_state
from fricjax.plant import PlantState, paper_joint, total_inertia
from fricjax.reference import paper_reference
from fricjax.simulate import Observation, simulate

ROOT = Path(__file__).resolve().parents[1]
PLAINJSON = ROOT / "fricjax" / "plainjson.py"
DT = 1e-3


def _frozen(g, i):
    """The proposed controller's gains with one node: memberships frozen at node ``i``."""
    fz = g.fuzzy

    def sel(a):
        return jnp.asarray(a)[i : i + 1]

    return g._replace(
        l=sel(g.l),
        kappa=sel(g.kappa),
        kappa_prime=sel(g.kappa_prime),
        fuzzy=fz._replace(nodes=sel(fz.nodes), alpha=sel(fz.alpha)),
    )


def _cases(j):
    gp = table2_proposed(j)
    return {
        "pd": (pd(), TABLE2_PD, lambda i: TABLE2_PD),
        "dob": (dob(2), table2_dob(j), lambda i: table2_dob(j)),
        # the observer's f_v on the reference velocity (observer_ff = 1), with a delay
        "dob_reference": (
            dob(2),
            table2_dob(j)._replace(observer_ff=1.0, delay=1.0),
            lambda i: table2_dob(j)._replace(observer_ff=1.0, delay=1.0),
        ),
        "proposed": (proposed(), gp, lambda i: _frozen(gp, i)),
    }


def test_period_map_is_the_simulators_period():
    """period_map, stepped from simulate's initial carry, gives simulate's trajectory."""
    j = paper_joint()
    ref = paper_reference()
    n = 200
    ref = ref._replace(**{f: getattr(ref, f)[:n] for f in ref._fields})
    assert float(ref.qd[0]) == 0.0  # at rest: simulate's k = 0 filter case is the formula's
    for ctrl, g in ((proposed(), table2_proposed(j)), (dob(2), table2_dob(j))):
        tr = simulate(j, ctrl, g, ref)
        key = jax.random.PRNGKey(0)
        noise = j.torque_noise * jax.random.normal(key, (n,))
        q0 = ref.q[0]
        from fricjax.sensor import quantize

        qm0 = quantize(q0, j.sensor.counts_per_rev)
        obs0 = Observation(ref.t[0], jnp.asarray(DT), qm0, ref.qd[0], q0, ref.qd[0], ref.qdd[0])
        carry = (
            PlantState(q0, ref.qd[0], jnp.zeros(()), q0, ref.qd[0]),
            qm0,
            ref.qd[0],
            jnp.zeros(()),
            jnp.zeros(()),
            ctrl.init(g, obs0),
        )
        step = period_map(j, ctrl, g, dt=DT)

        def body(c, row, step=step):
            c2, tau = step(c, row)
            return c2, (c[0].q, tau)

        rows = (ref.t, ref.q, ref.qd, ref.qdd, noise, jnp.zeros(n))
        _, (qs, taus) = jax.jit(lambda c, r: jax.lax.scan(body, c, r))(carry, rows)
        np.testing.assert_allclose(qs, tr.q, rtol=0, atol=1e-12)
        np.testing.assert_allclose(taus, tr.tau_cmd, rtol=0, atol=1e-9)


def _jacobian(j, ctrl, gains, v, substeps):
    """jax.jacfwd of one period at the node's steady motion (v, z_ss, tau = F_ss)."""
    fl = friction_linear(j.friction, v, DT, quasi_static=False)
    z0 = v / fl.r if fl.r > 0 else 0.0
    F = float(steady_state(j.friction, v))
    obs0 = Observation(0.0, jnp.asarray(DT), 0.0, v, 0.0, v, 0.0)
    carry = (PlantState(0.0, v, z0, 0.0, v), -v * DT, v, F, F, ctrl.init(gains, obs0))
    carry = jax.tree_util.tree_map(lambda x: jnp.asarray(x, float), carry)
    flat, unflat = jax.flatten_util.ravel_pytree(carry)
    step = period_map(j, ctrl, gains, dt=DT, substeps=substeps)
    row = tuple(jnp.asarray(x, float) for x in (0.0, 0.0, v, 0.0, 0.0, 0.0))

    def f(x):
        return jax.flatten_util.ravel_pytree(step(unflat(x), row)[0])[0]

    return np.asarray(jax.jacfwd(f)(flat))


_CARRY_NAMES = ["q", "qd", "z", "q_link", "qd_link", "q_prev", "vf_prev", "tau_prev", "tau_m"]
_CTRL_NAMES = {
    "pd": [],
    "dob": ["c:y1", "c:y2", "c:vlp", "c:tau1", "c:tau2"],
    "dob_reference": ["c:y1", "c:y2", "c:vlp", "c:tau1", "c:tau2"],
    "proposed": ["c:z_hat"],
}


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["pd", "dob", "dob_reference", "proposed"])
def test_matrices_equal_jacfwd_of_the_simulated_period(kind):
    """A + B K C (exact ZOH) against jacfwd of simulate's period at every node: equal up to the
    simulator's own integration error, which falls with the sub-step (where the bristle rate
    r h < 1, second order). The DOB's stored reference velocities (its carry's last two
    entries) are driven by the reference alone (their deviations stay 0), so no model states."""
    j = paper_joint(ripple_amplitude=0.0)  # the ripple is an exogenous disturbance
    ctrl, g, at_node = _cases(j)[kind]
    model_kind = "dob" if kind == "dob_reference" else kind
    nodes = np.asarray(table2_proposed(j).fuzzy.nodes)
    names = _CARRY_NAMES + _CTRL_NAMES[kind]
    for i, v in enumerate(nodes):
        v = float(v)
        m = sampled_model(
            j, controller_lti(model_kind, g, v, DT), v, DT, quasi_static=False, encoder_noise=False
        )
        Acl = m.closed(KINDS[model_kind].to_K(g))
        idx = [m.names.index(nm) for nm in names]
        M = Acl[np.ix_(idx, idx)]
        scale = np.abs(M).max()
        n = len(names)
        errs = [
            np.abs(_jacobian(j, ctrl, at_node(i), v, ss)[:n, :n] - M).max() / scale
            for ss in (10, 160)
        ]
        assert errs[0] < 2e-3, (kind, v, errs)  # 1.6e-3 measured: the v = 0 bristle spring
        assert errs[1] < min(5e-6, errs[0] / 10), (kind, v, errs)


def test_quasi_static_and_anchored_reductions_keep_the_spectrum():
    """Eliminating a fast friction state (|r| dt >= 5), or the bristle anchor at v = 0 (a mode
    at exactly 1 that no controller moves), leaves the other eigenvalues in place."""
    j = paper_joint()
    g = table2_proposed(j)
    K = KINDS["proposed"].to_K(g)
    for v in (0.0, 0.5):
        lti = controller_lti("proposed", g, v, DT)
        full = sampled_model(j, lti, v, DT, quasi_static=False).closed(K)
        red = sampled_model(j, lti, v, DT).closed(K)
        ef = np.sort_complex(np.linalg.eigvals(full))
        er = np.sort_complex(np.linalg.eigvals(red))
        assert full.shape[0] == red.shape[0] + 1
        # every eigenvalue of the reduced loop is one of the full loop's (to 1e-3)
        for lam in er:
            if abs(lam) > 1e-6:
                assert np.min(np.abs(ef - lam)) < 1e-3 * max(1.0, abs(lam)), (v, lam)


def test_certify_matches_eigenvalues_and_batches():
    j = paper_joint()
    g = table2_proposed(j)
    box = {"inertia": 0.2, "sigma0": 0.2}
    vs = build_vertices("proposed", g, j, box)
    # nominal + 4 corners where both enter (|v| <= 0.01: bristle dynamics), nominal + 2 where
    # sigma0 does not (quasi-static friction): merged
    per_node = {v: int(np.sum(vs.node == v)) for v in np.unique(vs.node)}
    assert per_node == {-0.5: 3, -0.1: 3, -0.01: 5, 0.0: 5, 0.01: 5, 0.1: 3, 0.5: 3}
    keep = ~np.isin(vs.node, [-0.01, 0.01])  # no (kp, kd) stabilizes these frozen nodes
    rho = spectral_radii(vs, KINDS["proposed"].to_K(g))[keep]
    c = certify_sampled("proposed", g, j, box)
    assert sorted(c.excluded_nodes) == [-0.01, 0.01] and c.rho.shape == rho.shape
    assert c.ok is False and c.margin == pytest.approx(1 - rho.max())  # Table II: unstable
    cands = [g._replace(k_p=kp, k_d=kd) for kp, kd in ((1.8, 0.14), (100.0, 0.6), (300.0, 1.0))]
    cb = certify_sampled("proposed", cands, j, box)
    for k, gk in enumerate(cands):
        single = certify_sampled("proposed", gk, j, box)
        assert cb.margin[k] == pytest.approx(single.margin, rel=1e-12, abs=1e-15)
        assert bool(cb.ok[k]) == single.ok


def test_infeasible_request_names_the_binding_constraint():
    j = paper_joint()
    r = synthesize_search("pd", TABLE2_PD, j, {}, chatter_bound=1e-7, points=9, refine=0)
    assert r.status == "infeasible" and "chatter bound" in r.binding
    r = synthesize_search("pd", TABLE2_PD, j, {}, exclude=False, points=9, refine=0)
    assert r.status == "infeasible" and "v = -0.01" in r.binding


@pytest.fixture(scope="module")
def synthesized():
    j = paper_joint()
    J = float(total_inertia(j))
    g0 = table2_proposed(j, ff_inertia=J)._replace(k_z=4 * 1574.9)
    box = {"inertia": 0.2, "sigma0": 0.2, "stiffness": 0.2}
    r = synthesize_search("proposed", g0, j, box, points=15, refine=2)
    return j, box, r


def test_synthesized_is_certified_and_stable_on_sampled_joints(synthesized):
    """Every vertex certified; the simulated loop stays stable (never saturated) on joints drawn
    in the box."""
    j, box, r = synthesized
    assert r.status == "optimal", r.binding
    assert np.all(r.rho < 1)
    assert certify_sampled("proposed", r.gains, j, box).ok
    from fricjax.controllers import controller_for

    ref = paper_reference(duration=2.5)
    rng = np.random.default_rng(1)
    for _ in range(3):
        f = {k: 1 + w * rng.uniform(-1, 1) for k, w in box.items()}
        tr = simulate(scale_joint(j, f), controller_for(r.gains), r.gains, ref)
        assert not bool(tr.status.diverged)
        assert float(tr.status.saturated_fraction) == 0.0
        assert float(np.max(np.abs(tr.q - tr.q_ref)[ref.t >= 0.5])) < 5e-3


def test_sampled_certificate_checks_with_numpy_alone(synthesized, tmp_path):
    from fricjax.design.synthesize import sampled_to_json

    _, box, r = synthesized
    d = sampled_to_json(r, r.gains, {}, kind="proposed", joint_name="paper_joint", box=box)
    block = d["sampled"]
    assert block["P"]["common_status"] in ("feasible", "infeasible")
    assert block["certificate"] == ("common" if block["P"]["common"] else "frozen-vertex stability")
    path = tmp_path / "controller.json"
    path.write_text(json.dumps(d))
    bad = json.loads(path.read_text())
    bad["sampled"]["vertices"][0]["A_cl"] = (
        1.02 * np.asarray(bad["sampled"]["vertices"][0]["A_cl"])
    ).tolist()
    badp = tmp_path / "bad.json"
    badp.write_text(json.dumps(bad))
    code = f"""
        import importlib.util, sys
        sys.modules["jax"] = None  # as if JAX were not installed
        spec = importlib.util.spec_from_file_location("pj", {str(PLAINJSON)!r})
        pj = importlib.util.module_from_spec(spec); spec.loader.exec_module(pj)
        a = pj.verify_sampled({str(path)!r})
        b = pj.verify_sampled({str(badp)!r})
        assert not any(m.startswith("fricjax") or (m.startswith("jax")
                       and sys.modules[m] is not None) for m in sys.modules)
        print(a["ok"], b["ok"], a["n_vertices"], float(a["rho"].max()))
    """
    out = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr
    ok_a, ok_b, m, rmax = out.stdout.split()
    assert ok_a == "True" and ok_b == "False"
    assert int(m) == len(r.vertices.node)
    assert float(rmax) == pytest.approx(float(r.rho.max()), rel=1e-9)


@pytest.mark.slow
def test_synthesize_cli_sampled_writes_a_numpy_checkable_certificate(tmp_path):
    from fricjax.app.cli import main
    from fricjax.design.synthesize import controller_from_json
    from fricjax.plainjson import verify_sampled

    out = tmp_path / "controller.json"
    rc = main(["synthesize", "--kind", "pd", "--box-width", "0", "--out", str(out)])
    d = json.loads(out.read_text())
    assert rc == 0 and d["status"] == "optimal"
    assert {"dt", "vertices", "P", "predicted_chatter"} <= set(d["sampled"])
    assert "A_cl" in d["sampled"]["vertices"][0]
    assert verify_sampled(d)["ok"]
    g = controller_from_json(d)
    assert g.kp == pytest.approx(-d["sampled"]["K"][0][0])
    last = d["simulated"]["rounds"][-1]
    assert not last["diverged"] and last["saturated"] == 0.0


@pytest.mark.slow
def test_shipped_synthesized_controller_is_what_the_code_measures():
    """The demo's cached row (fricjax/data/synthesized.json): its gains pass the sampled
    certificate over the +-20 % box (recomputed here, not read from the file), and simulated on
    the built-in joint they give the RMS and chatter the file recorded for the chosen round."""
    from importlib import resources

    from fricjax.controllers import controller_for, gains_from_dict
    from fricjax.design.sampled_model import default_box
    from fricjax.metrics import score

    d = json.loads((resources.files("fricjax") / "data" / "synthesized.json").read_text())
    g = gains_from_dict(d["controller"])
    joint = paper_joint()
    cert = certify_sampled("proposed", g, joint, default_box())
    assert cert.ok and cert.margin > 0
    assert sorted(map(float, cert.excluded_nodes)) == sorted(
        map(float, d["sampled"]["info"]["unstabilizable_nodes"])
    )
    sc = score(simulate(joint, controller_for(g), g, paper_reference()))
    chosen = d["simulated"]["rounds"][d["simulated"]["chosen"]]
    np.testing.assert_allclose(sc.rms, chosen["rms"], rtol=1e-9)
    np.testing.assert_allclose(sc.chatter, chosen["chatter"], rtol=1e-9)
    assert sc.chatter <= d["simulated"]["chatter_bound"] and sc.saturated == 0.0
