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
