"""Issue 24: the design chain on a user's drive: the chatter bound its drive sets, the nodes a
certificate must leave out (and why), the penalty that holds the bound as stated, the plants
drawn from what was identified, the baselines' feed-forward."""

import json
import math
import re
from pathlib import Path

import jax
import numpy as np
import pytest

from fricjax.controllers import pd
from fricjax.controllers.pd_control import PDGains
from fricjax.friction import StribeckParams
from fricjax.metrics import (
    DESIGN_DAMPING,
    PHASE_BUDGET,
    chatter,
    design_bandwidth,
    drive_chatter_bound,
    feedforward_chatter,
    loop_chatter,
)
from fricjax.plant import paper_joint, rigid
from fricjax.reference import Reference
from fricjax.sensor import Sensor
from fricjax.simulate import simulate


def _rigid_joint(J=0.005, counts=2**14, noise=0.0, cutoff=200.0, fv=0.01):
    fr = StribeckParams.symmetric(1e-12, 1e-12, 1.0, 2.0, fv)  # the noise loop: viscous only
    return rigid(paper_joint())._replace(
        inertia=J,
        friction=fr,
        ripple_amplitude=0.0,
        torque_limit=math.inf,
        torque_noise=noise,
        current_lag=0.0,
        sensor=Sensor(counts, cutoff),
    )


def test_design_bandwidth_is_the_phase_budget():
    # no filter, no lag: w dt (delay + 1/2) = 30 degrees exactly
    j = _rigid_joint(cutoff=math.inf)
    assert design_bandwidth(j) == pytest.approx(PHASE_BUDGET / 1.5e-3, rel=1e-9)
    w = design_bandwidth(_rigid_joint())  # with the 200 Hz filter: lower
    assert w < PHASE_BUDGET / 1.5e-3
    assert w * 1.5e-3 + math.atan(w / (2 * math.pi * 200)) == pytest.approx(PHASE_BUDGET)


@pytest.mark.parametrize("counts,noise", [(2**14, 0.0), (2**17, 0.002)])
def test_loop_chatter_matches_a_simulation(counts, noise):
    """The Lyapunov figure against fricjax's nonlinear loop (the quantizer itself, not white
    noise): a PD of the design bandwidth tracking a slow ramp (the encoder steps through its
    quanta, no feed-forward chatter)."""
    j = _rigid_joint(counts=counts, noise=noise)
    J, w = 0.005, design_bandwidth(j)
    t = np.arange(0.0, 3.0, 1e-3)
    ref = Reference(t, 0.3 * t, 0.3 + 0 * t, 0 * t)
    g = PDGains(J * w * w, 2 * DESIGN_DAMPING * J * w)
    sim = float(chatter(simulate(j, pd(), g, ref, key=jax.random.PRNGKey(1))))
    assert loop_chatter(j) == pytest.approx(sim, rel=0.15)


def test_drive_bound_adds_the_feedforward():
    j = _rigid_joint(counts=2**17)
    t = np.arange(0.0, 3.0, 1e-3)
    ref = Reference(t, np.sin(3 * t), 3 * np.cos(3 * t), -9 * np.sin(3 * t))
    ff = feedforward_chatter(j, ref)
    assert ff > 0
    assert drive_chatter_bound(j, ref) == pytest.approx(loop_chatter(j) + ff)
    # a coarser encoder forces more chatter on the same loop; no limit enters it
    coarse = _rigid_joint(counts=2**14)
    assert loop_chatter(coarse) > 4 * loop_chatter(j)
    assert drive_chatter_bound(j._replace(torque_limit=1e-3)) == pytest.approx(loop_chatter(j))


def test_chatter_hinge_is_zero_up_to_the_bound():
    import jax.numpy as jnp
    from fricjax.tune.objective import CHATTER_SMOOTH, chatter_hinge

    x = jnp.array([-0.5, -0.05, 0.0])
    assert np.all(np.asarray(chatter_hinge(x)) == 0.0)
    s = CHATTER_SMOOTH
    # continuous with its slope at s, and the fair comparison's max(0, x) - s/2 beyond
    d = jax.grad(lambda y: chatter_hinge(y))
    assert float(d(s - 1e-9)) == pytest.approx(float(d(s + 1e-9)), abs=1e-6)
    assert float(chatter_hinge(0.3)) == pytest.approx(0.3 - s / 2)


def test_tuner_plants_from_an_identified_spec():
    """A rigid identified joint: the sweep's default spec refuses its link inertia; its
    identified spec draws only what was identified."""
    from fricjax.tune import plant_joints

    from fricjax.sweep.specs import identified_spec

    j = _rigid_joint()._replace(friction=paper_joint().friction, transmission=None, inertia=0.005)
    ps = plant_joints(j, 4, spec=identified_spec({}), seed=3)
    assert len(ps) == 4 and ps[0] is j
    inertias = [float(p.inertia) for p in ps[1:]]
    assert all(0.8 * 0.005 <= x <= 1.2 * 0.005 for x in inertias) and len(set(inertias)) == 3
    assert all(p.transmission is None and p.sensor == j.sensor for p in ps)


def test_tune_fields_refused_in_one_line(capsys):
    from fricjax.app.cli import main

    assert main(["tune", "--kind", "pd", "--fields", "kp,cutoff", "--steps", "0"]) == 2
    err = capsys.readouterr().err
    assert "--fields" in err and "cutoff" in err and "Traceback" not in err


def test_stribeck_slope_of_a_wild_fit_does_not_overflow():
    """An identified Stribeck velocity of nanometres per second with a steep shape (a fit a
    compliant joint's log can give): ``x^delta`` overflows a float at the fuzzy nodes; the
    sampled model's level and slope stay finite (the Coulomb level, flat), and agree with
    central differences where the map is smooth."""
    from fricjax.design.sampled_model import _level

    wild = StribeckParams(0.04, 0.04, 357.0, 91.0, 4.4e-9, 40.0, 0.02)
    assert _level(wild, 0.5) == (0.04, 0.0) and _level(wild, -0.5) == (0.04, 0.0)
    st = StribeckParams(0.04, 0.05, 0.07, 0.08, 0.02, 2.0, 0.01)
    for v in (0.003, -0.01, 0.05):
        h = 1e-7
        fd = (_level(st, v + h)[0] - _level(st, v - h)[0]) / (2 * h)
        assert _level(st, v)[1] == pytest.approx(fd, rel=1e-6)


UNSEEN = Path(__file__).parent / "data" / "unseen"


@pytest.mark.slow  # ~1 to 3 min per synthesis on 2 cores
@pytest.mark.parametrize(
    "joint,kinds", [("light", ("pd", "fuzzy_ff")), ("heavy", ("dob", "proposed"))]
)
def test_unseen_joint_defaults_certify_every_kind(joint, kinds, tmp_path, capsys):
    """Rigid rotary joints no part of fricjax was tuned on (tests/data/unseen: another
    simulator's logs, identified): `synthesize --kind K` with the defaults returns a
    frozen-vertex stability certificate for every kind, re-checked with numpy alone, on the
    joint's identified nodes (a PD or DOB too, not the paper's seven), and names each node it
    leaves out with a reason."""
    from fricjax.app.cli import main
    from fricjax.plainjson import verify_sampled

    params = UNSEEN / f"{joint}_params.json"
    assert params.exists(), f"{params} missing (tests/data/unseen/README.md says how it was made)"
    identified = set(json.loads(params.read_text())["fuzzy"]["nodes"])
    for kind in kinds:  # every kind on one of the two joints (each on both: issue 24's note)
        out = tmp_path / f"{kind}.json"
        assert main(["synthesize", str(params), "--kind", kind, "--out", str(out)]) == 0, kind
        text = capsys.readouterr().out
        assert "status optimal" in text and "chatter bound" in text
        c = json.loads(out.read_text())
        assert verify_sampled(str(out))["ok"], kind
        left = c["sampled"]["info"].get("left_out", {})
        assert set(map(float, left)) == set(
            map(float, c["sampled"]["info"]["unstabilizable_nodes"])
        )
        assert all(r.startswith("v = ") and "spectral radius" in r for r in left.values())
        covered = {v["node"] for v in c["sampled"]["vertices"]} | set(map(float, left))
        assert covered == identified, kind
        assert c["controller"]["kind"] == kind
        if kind in ("pd", "dob"):  # the fair comparison's feed-forward
            assert c["controller"]["ff_viscous"] > 0


@pytest.mark.slow
def test_infeasible_request_answers_with_the_nearest_feasible(tmp_path, capsys):
    from fricjax.app.cli import main

    out = tmp_path / "pd.json"
    argv = ["synthesize", str(UNSEEN / "light_params.json"), "--kind", "pd"]
    assert main([*argv, "--chatter-bound", "1e-4", "--out", str(out)]) == 3
    err = capsys.readouterr().err
    near = json.loads(out.read_text())["nearest_feasible"]
    printed = re.search(r"--chatter-bound ([0-9.e+-]+)", err).group(1)
    # printed to 3 digits rounded up, never below the bound found (which would not hold)
    assert near["chatter_bound"] > 1e-4 and float(printed) >= near["chatter_bound"]
    assert float(printed) <= near["chatter_bound"] * 1.01
    # the bound it prints is feasible
    assert main([*argv, "--chatter-bound", printed, "--out", str(out)]) == 0


@pytest.mark.slow  # ~1.5 min on 2 cores
def test_tune_restores_a_start_leaving_out_the_nodes_synthesize_leaves_out(tmp_path):
    """On an unseen joint whose v = 0 node no PD stabilizes together with the moving nodes
    (each alone is stabilizable), `tune` from the scaled template restores its start as
    `synthesize` would, leaving that node out of the certificate, instead of refusing (exit 3)."""
    from fricjax.app.cli import main

    out = tmp_path / "tuned.json"
    argv = ["tune", str(UNSEEN / "light_params.json"), "--kind", "pd", "--steps", "1"]
    argv += ["--method", "trust-region"]
    assert main([*argv, "--no-progress", "--out", str(out)]) == 0
    d = json.loads(out.read_text())
    cert = d["settings"]["certificate"][0]
    assert 0.0 in cert["excluded_nodes"]
    identified = json.loads((UNSEEN / "light_params.json").read_text())["fuzzy"]["nodes"]
    assert set(cert["nodes"]) == set(identified)


def test_nearest_box_width_bisects_the_box_the_flag_gives(monkeypatch):
    """The largest box width is searched over the box ``--box-width w`` gives on the joint
    (``box_of``, here one identified parameter kept at its own width), never the built-in box,
    and not solved again at the request's width that failed."""
    import types

    from fricjax.design import nearest

    asked = []

    def search(kind, gains, joint, box, **kw):  # certified iff every stated width <= 0.07
        asked.append(dict(box))
        ok = box.get("inertia", 0.0) <= 0.07 and box.get("sigma0") == 0.3 if box else True
        return types.SimpleNamespace(status="optimal" if ok else "infeasible")

    loose = types.SimpleNamespace(info={"left_out": {}})
    monkeypatch.setattr(nearest, "synthesize_search", search)
    monkeypatch.setattr(nearest, "_quietest_candidate", lambda *a: (None, loose, None))
    box_of = lambda w: {"inertia": w, "sigma0": 0.3} if w > 0 else {}  # noqa: E731
    near = nearest.nearest_feasible(
        "pd", None, None, box_of(0.2), width=0.2, box_of=box_of, binding="box corners", steps=6
    )
    assert 0.07 - 0.2 / 2**6 <= near["box_width"] <= 0.07
    assert all(b == {} or b["sigma0"] == 0.3 for b in asked)
    assert all(b.get("inertia", 0.0) < 0.2 for b in asked)
    # the nominal models bind: no box width is offered
    assert (
        nearest.nearest_feasible("pd", None, None, box_of(0.2), binding="chatter bound")[
            "box_width"
        ]
        is None
    )


def test_sweep_of_a_tuned_dob_file_runs_its_own_gains_and_scaled_baselines():
    """A tuned DOB file on an identified joint: the sweep runs the file's DOB (not a baseline in
    its place) beside the PD scaled to the joint (not Table II's unscaled one)."""
    import argparse

    from fricjax.app.drive_cli import resolve_drive
    from fricjax.app.sweep_cli import _user_joint
    from fricjax.app.user_joint import scaled_baselines
    from fricjax.controllers.serialize import gains_to_dict
    from fricjax.params import joint_from_params

    plant = json.loads((UNSEEN / "light_params.json").read_text())
    args = argparse.Namespace(drive=None, reference=None, spec=None, duration=1.0, params=None)
    joint = joint_from_params(plant, resolve_drive(args, plant)[0])
    base, _ = scaled_baselines(joint)
    mine = base["dob"][1]._replace(kp=3.0 * base["dob"][1].kp)
    d = {"format": "fricjax.tuned/1", "controller": gains_to_dict(mine), "plant": plant}
    controllers, *_ = _user_joint(args, d, plant)
    assert controllers["dob"][1].kp == mine.kp
    assert controllers["pd"][1].kp == base["pd"][1].kp


def test_an_asymmetric_identified_interval_is_the_box_it_is():
    """A profile-likelihood interval of sigma0 wider above than 100 % (an unseen compliant
    joint's: [0.53, 2.39] x sigma0) is the sampled box's [down, up], its corners the interval's
    ends; before, its larger side (+-139 %) was refused as a half-width."""
    from fricjax.design.sampled_model import box_corners
    from fricjax.design.sampled_vertices import build_vertices
    from fricjax.drivespec import drive_from_json
    from fricjax.errors import ParameterError
    from fricjax.params import joint_from_params
    from fricjax.uncertainty import sampled_box, uncertainty_box
    from fricjax.user_joint import design_template

    params = json.loads((UNSEEN / "light_params.json").read_text())
    s0 = params["fuzzy"]["sigma0"]
    params["uncertainty"] = {"sigma0_identifiable": True, "sigma0_interval": [0.53 * s0, 2.39 * s0]}
    box = sampled_box(uncertainty_box(params))
    assert box["sigma0"] == pytest.approx([0.47, 1.39]) and box["inertia"] == 0.2
    f = sorted({c["sigma0"] for c in box_corners({"sigma0": box["sigma0"]})})
    assert f == pytest.approx([0.53, 1.0, 2.39])
    joint = joint_from_params(params, drive_from_json(params["drive"]))
    g = design_template("pd", joint)
    vs = build_vertices("pd", g, joint, {"sigma0": box["sigma0"]}, nodes=(0.0,))
    # at v = 0 (the presliding spring, where sigma0 enters): the nominal and the two ends
    assert sorted(c["sigma0"] for c in vs.corner) == pytest.approx([0.53, 1.0, 2.39])
    with pytest.raises(ParameterError, match="box.sigma0"):
        build_vertices("pd", g, joint, {"sigma0": [1.0, 0.2]}, nodes=(0.1,))


def test_the_identified_dob_observes_the_reference_unless_asked():
    """On an identified joint the DOB template observes the reference's nominal model (the
    strongest DOB measured on EMPS); `--observer-ff` (the rules' observer_ff) overrides it; the
    built-in joint's DOB keeps the measured motion (the fair comparison's baseline)."""
    from fricjax.design_chain import make_rules, template
    from fricjax.drivespec import drive_from_json
    from fricjax.params import joint_from_params
    from fricjax.reference import paper_reference

    params = json.loads((UNSEEN / "light_params.json").read_text())
    spec = drive_from_json(params["drive"])
    joint, ref = joint_from_params(params, spec), paper_reference(duration=1.0)
    rules = make_rules(joint, None, params, spec, ref, "paper", "light")
    assert template("dob", rules).observer_ff == 1.0
    assert template("dob", rules._replace(observer_ff="measured")).observer_ff == 0.0
    assert rules.nodes == tuple(params["fuzzy"]["nodes"])
    builtin = make_rules(paper_joint(), None, None, spec, ref, "paper", "paper_joint")
    assert template("dob", builtin).observer_ff == 0.0 and builtin.nodes is None
