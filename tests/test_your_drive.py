"""Issue 18: the user's drive end to end on EMPS (a real 95 kg linear axis, 1 kHz): the drive
stated once (drive.json), what identify reads from the log, the reference, the sweep of the
identified joint, and the whole chain from the CLI."""

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from fricjax.app.cli import _join_negative_lists, main
from fricjax.drivespec import (
    DriveSpec,
    apply_drive,
    drive_from_json,
    drive_from_log,
    drive_to_json,
    read_reference_csv,
    units,
)
from fricjax.errors import DataError, ParameterError

EMPS = Path(__file__).parent / "data" / "emps" / "emps_estimation.csv"


def test_drive_json_round_trip_and_defaults():
    s = DriveSpec(kind="prismatic", effort_limit=200.0, dt=1e-3, encoder_step=5e-8)
    d = json.loads(json.dumps(drive_to_json(s)))
    assert drive_from_json(d) == s
    assert d["units"]["effort"] == "N" and units("revolute")["gamma"] == "rad/(N m)"
    # defaults: today's Joint (no limit, 2^20 counts/rev, 200 Hz filter)
    from fricjax.plant import Joint

    j = apply_drive(Joint(1.0, None), DriveSpec())
    assert math.isinf(j.torque_limit) and j.delay == 0
    assert j.sensor.counts_per_rev == pytest.approx(2.0**20)
    assert drive_to_json(DriveSpec())["effort_limit"] == "inf"


def test_drive_json_errors_name_the_field():
    with pytest.raises(ParameterError, match="drive.delay"):
        drive_from_json({"delay": 2})
    with pytest.raises(DataError, match="drive.kind"):
        drive_from_json({"kind": "linear"})
    with pytest.raises(DataError, match="torque_limt"):
        drive_from_json({"torque_limt": 1})


def test_drive_from_emps_log():
    df = pd.read_csv(EMPS)
    s, notes = drive_from_log(df.t, df.q, df.tau, "prismatic")
    assert s.dt == pytest.approx(1e-3)
    peak = float(np.max(np.abs(df.tau)))
    assert s.effort_limit == pytest.approx(1.5 * peak)
    # every logged position step is a multiple of the quantum found
    r = np.abs(np.diff(df.q.to_numpy())) / s.encoder_step
    assert s.encoder_step > 0 and np.mean(np.abs(r - np.round(r)) < 0.1) > 0.95
    assert any("assumed" in n for n in notes)


def test_no_quantum_means_perfect_encoder():
    t = np.arange(1000) * 1e-3
    q = np.sin(t) + 1e-3 * np.random.default_rng(0).standard_normal(1000)
    s, notes = drive_from_log(t, q, np.cos(t), "revolute")
    assert s.encoder_step == 0 and any("perfect encoder" in n for n in notes)


def test_negative_node_list_parses():
    assert _join_negative_lists(["identify", "x.csv", "--nodes", "-0.12,0,0.12"]) == [
        "identify",
        "x.csv",
        "--nodes=-0.12,0,0.12",
    ]
    assert _join_negative_lists(["--sigma0", "-1"]) == ["--sigma0", "-1"]  # not a list


def test_reference_csv(tmp_path):
    t = np.arange(0, 2.0, 0.002)
    p = tmp_path / "ref.csv"
    pd.DataFrame({"t": t, "q_ref": 0.1 * np.sin(2 * np.pi * 0.5 * t)}).to_csv(p, index=False)
    r = read_reference_csv(p, 1e-3)
    assert r.t[1] == pytest.approx(1e-3) and len(r.t) == 1999
    # derivatives against the analytic ones away from the ends
    mid = slice(200, -200)
    w = 2 * np.pi * 0.5
    np.testing.assert_allclose(r.qd[mid], 0.1 * w * np.cos(w * r.t[mid]), atol=2e-3)
    pd.DataFrame({"t": t, "pos": t}).to_csv(p, index=False)
    with pytest.raises(DataError, match="q_ref"):
        read_reference_csv(p, 1e-3)


def test_coulomb_viscous_fit_recovers_levels():
    from fricjax.identify.coulomb_viscous import fit_coulomb_viscous

    v = np.array([0.05, 0.1, 0.2, -0.05, -0.1, -0.2])
    f = np.where(v > 0, 10 + 200 * v, -(8 + 200 * -v))
    assert fit_coulomb_viscous(v, f) == pytest.approx((10.0, 8.0, 200.0))


def test_report_warns_on_implausible_fit():
    from fricjax.identify.report import warning_lines

    p = {
        "kind": "prismatic",
        "stribeck": {"fc_pos": 10, "fc_neg": 10, "fs_pos": 5, "fs_neg": 0.0, "vs": 0.01},
        "fuzzy": {"nodes": [-0.1, -0.001, 0, 0.001, 0.1]},
        "quality": {"segments": [{"velocity": 0.08}, {"velocity": -0.12}]},
    }
    w = " ".join(warning_lines(p))
    assert "fs_pos 5 < Coulomb level fc_pos 10 N" in w
    assert "fs_neg is 0 N" in w
    assert "below the slowest steady segment" in w and "Stribeck velocity" in w


def test_identified_spec_perturbs_only_what_the_joint_has():
    from fricjax.sweep.specs import identified_spec

    unc = {"sigma0_interval": [1.0e6, 5.0e6], "sigma0_identifiable": True}
    s = identified_spec({"fuzzy": {"sigma0": 2.0e6}, "uncertainty": unc})
    assert "link_inertia" not in s.parameters and "stiffness" not in s.parameters
    assert s.parameters["sigma0"] == ("uniform", 1.0e6, 5.0e6, 3.0)
    # an interval identify could not bound (flat profile) is not drawn from: the stated width
    unc = {"sigma0_interval": [10.0, 1e8], "sigma0_identifiable": False}
    s = identified_spec({"fuzzy": {"sigma0": 2.0e6}, "uncertainty": unc})
    assert s.parameters["sigma0"].kind == "relative" and s.parameters["sigma0"].b == 0.2


def test_one_uncertainty_box_feeds_the_continuous_lmi_the_sampled_certificate_and_the_sweep():
    """fricjax.uncertainty: the identified sigma0 interval sets the continuous LMI's dsigma0,
    the sampled certificate's box entry (the interval's two ends, ``[down, up]``) and the
    sweep's draw."""
    from examples import params_dict

    from fricjax.design.synthesize import params_from_json
    from fricjax.sweep.specs import identified_spec
    from fricjax.uncertainty import sampled_box, uncertainty_box

    d = params_dict()
    s0 = d["fuzzy"]["sigma0"]
    d["uncertainty"] = {"sigma0_interval": [0.9 * s0, 1.3 * s0], "sigma0_identifiable": True,
                        "dd0": 0.25 * d["fuzzy"]["d0"]}  # fmt: skip
    box = uncertainty_box(d)
    assert box.source["sigma0"] == box.source["d0"] == "identified"
    assert box.source["inertia"] == "stated +-20 %"
    _, _, (ds, dd) = params_from_json(d)
    assert math.isclose(ds, 0.3 * s0) and math.isclose(dd, 0.25 * d["fuzzy"]["d0"])
    sb = sampled_box(box)
    assert sb["sigma0"] == pytest.approx([0.1, 0.3]) and sb["inertia"] == 0.2 and "d0" not in sb
    lo, hi = identified_spec(d).parameters["sigma0"][1:3]
    assert math.isclose(lo, 0.9 * s0) and math.isclose(hi, 1.3 * s0)
    # the built-in joint: every parameter at the stated width, as the sampled default box
    from fricjax.design.sampled_model import default_box

    assert sampled_box(uncertainty_box(None)) == default_box(0.2)


@pytest.mark.slow  # ~2 min: identify, three syntheses, three tunings, a sweep
def test_emps_chain_from_the_cli(tmp_path, capsys):
    """identify -> synthesize (proposed, PD, DOB: each certified on the sampled loop over the
    +-20 % box) -> tune each from its synthesis (2 certified steps) -> sweep the identified
    drive with the tuned PD and DOB as baselines, on EMPS with the drive read from the log
    (force limit 1.5x the log's range, 1 kHz, its encoder step). Every controller is certified,
    tuning never makes one worse, none diverges on the held-out joints and each saturates in
    under 5 % of the periods. (Which one wins depends on the tuning budget: docs/your_joint.md.)"""
    params = tmp_path / "params.json"
    argv = ["identify", str(EMPS), "--position-unit", "m", "--effort-unit", "N"]
    assert main([*argv, "--out", str(params), "--no-progress"]) == 0
    err = capsys.readouterr().err
    assert "inertia 9" in err and "kg" in err and "warning:" in err
    d = json.loads(params.read_text())
    assert d["drive"]["kind"] == "prismatic" and d["drive"]["dt"] == pytest.approx(1e-3)
    assert len(d["reference"]["q"]) == 24841
    tuned = {}
    for kind in ("proposed", "pd", "dob"):
        ctrl = tmp_path / f"controller-{kind}.json"
        rc = main(["synthesize", str(params), "--kind", kind, "--out", str(ctrl)])
        out = capsys.readouterr().out
        assert rc == 0 and "status optimal" in out and " m chatter" in out and " N " in out
        c = json.loads(ctrl.read_text())
        assert c["plant"]["drive"]["kind"] == "prismatic" and c["sampled"]["rho_max"] < 1
        from fricjax.plainjson import verify_sampled

        assert verify_sampled(str(ctrl))["ok"]  # the certificate, with numpy alone
        tuned[kind] = tmp_path / f"tuned-{kind}.json"
        argv = ["tune", str(params), "--start", str(ctrl), "--out", str(tuned[kind])]
        argv += ["--method", "trust-region"]  # lean: two iterations
        argv += ["--plants", "2"]  # robust over what was identified (lean: 2 plants)
        assert main([*argv, "--steps", "2", "--duration", "3", "--no-progress"]) == 0
        out = capsys.readouterr().out
        certified = "all certified (frozen-vertex stability, sampled loop, the joint's uncertainty"
        assert certified in out
        assert "reference: the log" in out
        t = json.loads(tuned[kind].read_text())
        assert t["controller"]["kind"] == kind and t["rms_final"] <= t["rms_initial"]
    sw = tmp_path / "sw"
    argv = ["sweep", str(tuned["proposed"]), "--baseline", str(tuned["pd"])]
    argv += ["--baseline", str(tuned["dob"]), "--samples", "8", "--duration", "3"]
    assert main([*argv, "--seed", "7", "--out", str(sw), "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "saturated" in out and " m," in out
    s = json.loads((sw / "summary.json").read_text())
    assert set(s["controllers"]) == {"pd", "dob", "proposed"}
    assert "link_inertia" not in s["spec"]["parameters"]
    for k, c in s["controllers"].items():  # held-out joints
        assert c["saturated_periods_p95"] < 0.05 and c["diverged_fraction"] == 0, (k, c)
        # the sweep runs the tuned gains: its nominal-like median is near the tuned RMS
        t = json.loads(tuned[k].read_text())
        assert c["rms_median"] < 3 * t["rms_final"], (k, c["rms_median"], t["rms_final"])


def test_scaled_paper_reference_covers_the_log_motion():
    from fricjax.drivespec import scaled_paper_reference

    r = scaled_paper_reference({"q_min": 0.0, "q_max": 0.2, "speed": 0.12}, 1e-3, duration=10)
    assert np.max(r.q) <= 0.2 + 1e-9 and np.min(r.q) >= -1e-9
    assert np.max(np.abs(r.qd)) == pytest.approx(0.12, rel=0.05)


def test_sweep_of_a_params_file_runs_the_fuzzy_feedforward_too(tmp_path):
    """``fricjax sweep PARAMS.json``: the default set on an identified joint holds the fuzzy
    feed-forward (issue 24) beside PD, DOB and the proposed controller, each scaled to it."""
    from fricjax.app.cli import main

    params = Path(__file__).parent / "data" / "unseen" / "heavy_params.json"
    out = tmp_path / "sweep"
    argv = ["sweep", str(params), "--samples", "2", "--duration", "1", "--out", str(out),
            "--no-progress"]  # fmt: skip
    assert main(argv) == 0
    s = json.loads((out / "summary.json").read_text())
    assert set(s["controllers"]) == {"pd", "dob", "proposed", "fuzzy_ff"}
