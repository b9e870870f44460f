"""The demo's results.json has the fields it claims; synthesize's controller.json round-trips."""

import json
import math

import pytest

from fricjax.cli import main


@pytest.mark.slow
def test_demo_json_fields(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path), "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    saved = json.loads((tmp_path / "results.json").read_text())
    assert printed["rms"] == saved["rms"]
    for k in (
        "pd",
        "dob",
        "proposed",
        "pd_tuned",
        "dob_tuned",
        "proposed_tuned",
        "proposed_synthesized",
    ):
        assert k in saved["rms"]
    for k in ("pd", "dob", "proposed"):
        assert math.isfinite(saved["rms"][k]) and saved["rms"][k] > 0
        assert k in saved["chatter"]
    assert {"pd/proposed", "dob/proposed"} <= set(saved["ratios"])
    assert saved["dob_sweep"]["chosen_cutoff_hz"] in [
        r["cutoff_hz"] for r in saved["dob_sweep"]["runs"]
    ]
    for name in (
        "fig6_position.png",
        "fig7_errors.png",
        "friction_estimate.png",
        "stribeck_vs_fuzzy.png",
        "memberships.png",
    ):
        assert (tmp_path / name).stat().st_size > 1000
    _assert_headline_figures(saved)


#: The demo's headline figures (README "What the demo measures", docs/controllers.md) [rad]:
#: the value the demo prints (torque-noise seed 0) and the spread (max - min) of the same row
#: re-simulated over torque-noise seeds 0..5 (the sweep: over sweep seeds 0..3), measured with
#: fricjax at c537354 + issue 13 on CPU. A change that moves a figure by more than its noise
#: spread fails; the scatter itself is what the noise alone does.
HEADLINE = {
    "rms": {  # Table II gains, then every controller tuned alike
        "pd": (0.0126211, 3.3e-5),
        "dob": (0.00154795, 2.9e-5),  # the demo's chosen Q-filter cut-off: 20 Hz
        "proposed": (0.00351860, 3.4e-5),
        "pd_tuned": (3.63363e-4, 0.7e-6),
        "dob_tuned": (1.17600e-4, 5.1e-6),
        "proposed_tuned": (1.27755e-4, 3.4e-6),
    },
    "sweep_median": {
        "pd": (3.57174e-4, 6.8e-6),
        "dob": (1.21693e-4, 2.9e-6),
        "proposed": (1.85518e-4, 2.1e-5),
    },
}


def _assert_headline_figures(saved):
    for name, (value, spread) in HEADLINE["rms"].items():
        assert saved["rms"][name] == pytest.approx(value, abs=spread), name
    for name, (value, spread) in HEADLINE["sweep_median"].items():
        assert saved["sweep"]["rms_median"][name] == pytest.approx(value, abs=spread), name
    assert saved["dob_sweep"]["chosen_cutoff_hz"] == 20.0
    # the README's sentences: proposed beats PD 3.6x with Table II's gains, not the DOB;
    # tuned alike the DOB and the proposed controller are level (DOB/proposed 0.92)
    r = saved["rms"]
    assert r["pd"] / r["proposed"] == pytest.approx(3.59, abs=0.05)
    assert r["dob"] < r["proposed"]
    assert r["dob_tuned"] / r["proposed_tuned"] == pytest.approx(0.92, abs=0.06)


def test_synthesize_cli_roundtrip(tmp_path):
    from fricjax.lmi import verify_json
    from fricjax.synthesize import controller_from_json

    out = tmp_path / "controller.json"
    assert main(["synthesize", "--model", "continuous", "--out", str(out)]) == 0
    d = json.loads(out.read_text())
    for k in ("K", "P", "gamma", "status", "vertices", "controller"):
        assert k in d
    assert len(d["vertices"]) == 28 and {"A", "B1", "B2", "C1"} <= set(d["vertices"][0])
    assert verify_json(d).ok
    g = controller_from_json(d)
    assert g.k_z == pytest.approx(-d["K"][0][0]) and g.k_p == pytest.approx(-d["K"][0][1])


def test_synthesize_params_missing_key(tmp_path, capsys):
    p = tmp_path / "params.json"
    p.write_text(
        json.dumps(
            {"fuzzy": {"nodes": [0.0, 0.1], "alpha": [0.0, -1e4], "sigma0": 1e4, "d0": 0.02}}
        )
    )
    assert main(["synthesize", str(p), "--out", str(tmp_path / "c.json")]) == 2
    err = capsys.readouterr().err
    assert "inertia" in err and len(err.strip().splitlines()) == 1
