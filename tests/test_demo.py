"""The demo's results.json has the fields it claims; synthesize's controller.json round-trips."""

import json
import math

import pytest

from fricjax.app.cli import main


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
#: the value the demo prints and its noise scatter. Table II rows: torque-noise seed 0, spread
#: (max - min) over seeds 0..5. Tuned rows (fair comparison v2, robust-tuned gains): the median
#: over torque-noise seeds 0..4, with the spread of those five seeds. The sweep: 16 joints at
#: sweep seed 0, spread over sweep seeds 0..3. Measured with fricjax after issues 13 and 15 on
#: the CPU. A change that moves a figure by more than its noise spread fails.
HEADLINE = {
    "rms": {
        "pd": (0.0126211, 3.3e-5),
        "dob": (0.00154795, 2.9e-5),  # the demo's chosen Q-filter cut-off: 20 Hz
        "proposed": (0.00351860, 3.4e-5),
        "pd_tuned": (2.43887e-4, 3.9e-6),
        "dob_tuned": (9.59474e-5, 6.7e-6),
        "proposed_tuned": (1.33745e-4, 7.0e-6),
        "fuzzy_ff_tuned": (3.89467e-5, 3.6e-6),
        "proposed_synthesized": (2.81012e-4, 1e-9),  # seed 0, as synthesized.json recorded
    },
    "sweep_median": {
        "pd": (2.36399e-4, 4.9e-6),
        "dob": (9.41607e-5, 1.7e-6),
        "proposed": (1.58575e-4, 3.4e-5),
        "fuzzy_ff": (3.97320e-5, 8.2e-6),
    },
}


def _assert_headline_figures(saved):
    for name, (value, spread) in HEADLINE["rms"].items():
        assert saved["rms"][name] == pytest.approx(value, abs=spread), name
    for name, (value, spread) in HEADLINE["sweep_median"].items():
        assert saved["sweep"]["rms_median"][name] == pytest.approx(value, abs=spread), name
    assert saved["dob_sweep"]["chosen_cutoff_hz"] == 20.0
    # the README's sentences: proposed beats PD 3.6x with Table II's gains, not the DOB; tuned
    # by the same rules, the fuzzy feed-forward + DOB beats the strongest DOB 2.5x and the
    # paper's controller loses to it
    r = saved["rms"]
    assert r["pd"] / r["proposed"] == pytest.approx(3.59, abs=0.05)
    assert r["dob"] < r["proposed"]
    assert r["dob_tuned"] / r["fuzzy_ff_tuned"] == pytest.approx(2.46, abs=0.3)
    assert r["dob_tuned"] < r["proposed_tuned"]
