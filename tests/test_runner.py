"""The controller runner, the gains loader and the public drive stage (fricjax.runner,
fricjax.drive), and simulate with a plant other than the built-in joint."""

import importlib.resources
import io
import json
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from fricjax import drive as dr
from fricjax.app.cli import main
from fricjax.controllers import (
    TABLE2_PD,
    DOBGains,
    PDGains,
    ProposedGains,
    controller_for,
    gains_to_dict,
    table2_proposed,
)
from fricjax.controllers.feedforward import fuzzy_ff_gains
from fricjax.controllers.presets import table2_dob
from fricjax.errors import DataError, ParameterError
from fricjax.plant import paper_joint, plant_substep
from fricjax.reference import paper_reference
from fricjax.runner import Runner, SimulatedDrive, load_gains, presets_from_params
from fricjax.sensor import Sensor
from fricjax.simulate import Plant, rms_error, simulate

#: The shipped tuned-gains file (the fair comparison's seeds, fricjax.compare).
TUNED_GAINS_PATH = importlib.resources.files("fricjax") / "data" / "tuned_gains.json"
JOINT = paper_joint()
REF = paper_reference(duration=0.4)
GAINS = {"pd": TABLE2_PD, "dob": table2_dob(JOINT), "proposed": table2_proposed(JOINT)}
#: fuzzy_ff (adaptive) for the runner's reproduction test only (the other tests index GAINS)
FUZZY_FF = fuzzy_ff_gains(JOINT, gamma=20.0)


@pytest.fixture(scope="module")
def trajs():
    return {
        k: simulate(JOINT, controller_for(g), g, REF, key=jax.random.PRNGKey(2))
        for k, g in {**GAINS, "fuzzy_ff": FUZZY_FF}.items()
    }


@pytest.mark.parametrize("name", [*GAINS, "fuzzy_ff"])
def test_runner_reproduces_simulate(name, trajs):
    """Fed the simulator's observations, the runner gives its commands (to rounding)."""
    tr = trajs[name]
    r = Runner({**GAINS, "fuzzy_ff": FUZZY_FF}[name])
    tau = np.array(
        [
            r.step(t, q, qd, qr, qdr, qddr)
            for t, q, qd, qr, qdr, qddr in zip(
                *(np.asarray(x) for x in (REF.t, tr.q_meas, tr.qd_meas, REF.q, REF.qd, REF.qdd))
            )
        ]
    )
    ref = np.asarray(tr.tau_cmd)
    assert isinstance(r.step(0.4, 0.0, 0.0, 0.0, 0.0, 0.0), float)
    np.testing.assert_allclose(tau, ref, rtol=1e-12, atol=1e-12 * np.max(np.abs(ref)))


def test_reset_sets_the_initial_state():
    r = Runner(GAINS["dob"])
    r.reset(0.0, 0.0, 0.3, 0.0, 0.3, 0.0)
    assert float(r.state.vlp) == 0.3
    r2 = Runner(GAINS["dob"])
    r2.reset(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    a = [r.step(k * 1e-3, 0.0, 0.3, 0.0, 0.3, 0.0) for k in range(3)]
    b = [r2.step(k * 1e-3, 0.0, 0.3, 0.0, 0.3, 0.0) for k in range(3)]
    assert a[0] == b[0] and a[2] != b[2]  # the Q-filter's low-pass starts elsewhere


def test_load_gains_from_every_file_kind(tmp_path):
    tuned = load_gains(TUNED_GAINS_PATH)  # tuned-gains preset: proposed by default
    assert isinstance(tuned, ProposedGains)
    assert isinstance(load_gains(TUNED_GAINS_PATH, "dob"), DOBGains)
    assert load_gains(TUNED_GAINS_PATH, "dob", delay=0).delay == 0.0
    grad = load_gains(TUNED_GAINS_PATH.parent / "gradient_tuned.json")
    assert isinstance(grad, ProposedGains)
    ctrl = {"status": "optimal", "controller": gains_to_dict(GAINS["proposed"])}
    ctrl["pd"] = gains_to_dict(PDGains(5.0, 0.2))
    assert load_gains(ctrl, "pd") == PDGains(5.0, 0.2)
    assert isinstance(load_gains(ctrl), ProposedGains)
    assert load_gains(gains_to_dict(TABLE2_PD)) == TABLE2_PD
    with pytest.raises(DataError, match="controller"):
        load_gains({"controller": None})
    with pytest.raises(DataError, match="dob"):
        load_gains(ctrl, "dob")
    with pytest.raises(DataError, match="CONTROLLER_OR_TUNED.json"):
        load_gains(tmp_path / "missing.json")


def test_presets_from_a_params_file_without_a_joint():
    fz = GAINS["proposed"].fuzzy
    params = {
        "format": "fricjax.params/1",
        "inertia": 0.01,
        "stribeck": {"fv": 0.02},
        "fuzzy": {
            "nodes": np.asarray(fz.nodes).tolist(),
            "alpha": np.asarray(fz.alpha).tolist(),
            "sigma0": 1e4,
            "d0": 0.02,
            "membership": "triangular",
        },
    }
    p = presets_from_params(params, delay=1.0)
    assert p["pd"] == TABLE2_PD._replace(ff_inertia=0.01)
    assert p["dob"] == table2_dob(JOINT, ff_inertia=0.01)
    want = table2_proposed(JOINT, ff_inertia=0.01)
    for a, b in zip(jax.tree_util.tree_leaves(p["proposed"]), jax.tree_util.tree_leaves(want)):
        np.testing.assert_array_equal(a, b)
    assert load_gains(params, "dob", delay=0).delay == 0.0
    with pytest.raises(DataError, match="PARAMS.fuzzy"):
        presets_from_params({"inertia": 0.01})


def test_replay_cli(tmp_path, capsys, monkeypatch, trajs):
    tr = trajs["dob"]
    f = tmp_path / "c.json"
    f.write_text(json.dumps(gains_to_dict(GAINS["dob"])))
    rows = np.stack(
        [np.asarray(x) for x in (REF.t, jnp.full_like(REF.t, 1e-3), tr.q_meas, tr.qd_meas)]
        + [np.asarray(x) for x in (REF.q, REF.qd, REF.qdd)],
        axis=1,
    )
    text = "\n".join(",".join(repr(float(x)) for x in r) for r in rows) + "\n"
    monkeypatch.setattr("sys.stdin", io.StringIO(text))
    assert main(["replay", str(f), "--dob-order", "2"]) == 0
    out = np.array([float(x) for x in capsys.readouterr().out.split()])
    ref = np.asarray(tr.tau_cmd)
    np.testing.assert_allclose(out, ref, rtol=1e-12, atol=1e-12 * np.max(np.abs(ref)))
    monkeypatch.setattr("sys.stdin", io.StringIO("t,dt,q,qd,q_ref,qd_ref,qdd_ref\n"))
    assert main(["replay", str(f)]) == 2
    err = capsys.readouterr().err
    assert "stdin line 1" in err and "\n" not in err.strip()


def test_drive_stage_order_and_step_zero():
    d = dr.Drive(effort_limit=1.0, effort_noise=0.0, delay=1.0, current_lag=0.0)
    s = dr.drive_init(d, 0.1, 0.5)
    qm, qdm = dr.sense(d, s, 0.1 + 1e-3, 1e-3)
    assert float(qdm) == 0.5  # period 0: the filter is not run
    res = 2 * np.pi / 2**20
    assert float(qm) == round((0.1 + 1e-3) / res) * res
    # delay: the previous command (0 at k = 0), before the clip; noise after the clip
    assert float(dr.applied_effort(d, s, 5.0, 0.25)) == 0.25
    s = dr.drive_update(s, qm, qdm, 5.0, 0.0)
    assert float(dr.applied_effort(d, s, 0.0, 0.25)) == 1.25
    qm2, qdm2 = dr.sense(d, s, 0.1 + 2e-3, 1e-3)
    beta = np.exp(-2 * np.pi * 200.0 * 1e-3)
    np.testing.assert_allclose(
        float(qdm2), beta * 0.5 + (1 - beta) * (float(qm2) - float(qm)) / 1e-3, rtol=1e-14
    )
    obs0 = dr.first_observation(0.0, 1e-3, 0.1, 0.5, 2.0, d)
    assert float(obs0.q) == float(dr.sense(d, dr.drive_init(d, 0.1, 0.5), 0.1, 1e-3)[0])
    assert float(obs0.qd) == 0.5 and float(obs0.q_ref) == 0.1
    assert float(dr.lag_gain(d, 1e-4)) == 1.0
    with pytest.raises(ParameterError, match="drive.delay"):
        dr.validate_drive(d._replace(delay=0.5))


def test_simulate_with_an_external_plant_and_the_joints_drive(trajs):
    """The built-in mechanics wrapped as a Plant give the built-in trajectory."""

    def init(j, q0, qd0):
        from fricjax.plant import PlantState

        return PlantState(q0, qd0, jnp.zeros(()), q0, qd0)

    mine = Plant(init, lambda j, s, tau, h: plant_substep(j, s, tau, h))
    g = GAINS["proposed"]
    ext = simulate(
        JOINT,
        controller_for(g),
        g,
        REF,
        key=jax.random.PRNGKey(2),
        plant=mine,
        drive=dr.drive_of(JOINT),
    )
    np.testing.assert_allclose(ext.q, trajs["proposed"].q, rtol=0, atol=1e-15)
    np.testing.assert_allclose(ext.tau, trajs["proposed"].tau, rtol=0, atol=1e-12)


def test_simulate_with_a_recorded_plant():
    """A plant that replays recorded positions: the encoder and the controller see them."""
    n = len(REF.t)
    rec = jnp.asarray(REF.q) + 1e-3

    class RecState(NamedTuple):
        q: jax.Array
        qd: jax.Array
        k: jax.Array

    plant = Plant(
        lambda p, q0, qd0: RecState(p[0], jnp.zeros(()), jnp.asarray(0)),
        lambda p, s, tau, h: (RecState(p[jnp.minimum(s.k + 1, n - 1)], s.qd, s.k + 1), 0.0),
    )
    tr = simulate(rec, controller_for(TABLE2_PD), TABLE2_PD, REF, substeps=1, plant=plant)
    np.testing.assert_allclose(tr.q, rec, rtol=0, atol=0)
    assert abs(float(tr.q_meas[7]) - float(rec[7])) < 1e-5  # the encoder read the recording
    pd = -3.6 * (tr.q_meas - REF.q) - 0.21 * (tr.qd_meas - REF.qd)
    np.testing.assert_allclose(tr.tau_cmd, pd, rtol=1e-12, atol=1e-15)


def test_simulated_drive_matches_the_simulator(trajs):
    """SimulatedDrive + Runner + the joint's own sub-steps reproduce simulate's loop."""
    g = GAINS["dob"]
    d = SimulatedDrive(dr.drive_of(JOINT), dt=1e-3, substeps=10)
    noise = d.noise(jax.random.PRNGKey(2), len(REF.t))
    r = Runner(g)
    from fricjax.plant import PlantState

    step = jax.jit(lambda s, tau: plant_substep(JOINT, s, tau, 1e-4)[0])
    s = PlantState(*(jnp.asarray(x) for x in (REF.q[0], REF.qd[0], 0.0, REF.q[0], REF.qd[0])))
    d.reset(REF.q[0], REF.qd[0])
    qs = []
    for k in range(200):
        qs.append(float(s.q))
        qm, qdm = d.sense(float(s.q))
        tau = r.step(REF.t[k], qm, qdm, REF.q[k], REF.qd[k], REF.qdd[k])
        for tau_m in d.act(tau, noise[k]):
            s = step(s, tau_m)
    np.testing.assert_allclose(qs, trajs["dob"].q[:200], rtol=0, atol=1e-12)


class _MassState(NamedTuple):
    q: jax.Array
    qd: jax.Array


def _mass_step(p, s, tau, h):
    f = p["fc"] * jnp.tanh(s.qd / 1e-2)
    qd = s.qd + h * (tau - f) / p["m"]
    return _MassState(s.q + h * qd, qd), f


#: A user's plant (semi-implicit Euler mass with smooth Coulomb friction), as docs/deploy.md.
MASS = Plant(lambda p, q0, qd0: _MassState(q0, qd0), _mass_step)


@pytest.mark.parametrize(
    "name",
    [
        "pd",
        pytest.param("dob", marks=pytest.mark.slow),
        pytest.param("proposed", marks=pytest.mark.slow),
    ],
)
def test_external_plant_under_jit_vmap_grad(name):
    """Every controller kind on an external plant: jit, vmap over its params, and a gradient
    with respect to them equal to central finite differences."""
    g = GAINS[name]
    ref = paper_reference(duration=0.3)
    drive = dr.Drive(effort_limit=2.0, sensor=Sensor(math.inf, math.inf))

    def loss(m):
        p = {"m": m, "fc": jnp.asarray(0.03)}
        tr = simulate(p, controller_for(g), g, ref, plant=MASS, drive=drive, substeps=2)
        return rms_error(tr, t0=0.1)

    one = jax.jit(loss)(0.01)
    batch = jax.vmap(loss)(jnp.array([0.01, 0.02]))
    np.testing.assert_allclose(batch[0], one, rtol=1e-12)
    assert float(batch[1]) != float(one)
    grad = float(jax.grad(loss)(0.01))
    eps = 1e-6
    fd = (float(loss(0.01 + eps)) - float(loss(0.01 - eps))) / (2 * eps)
    assert grad != 0.0
    np.testing.assert_allclose(grad, fd, rtol=1e-4)
