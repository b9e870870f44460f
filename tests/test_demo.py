"""``fricjax reproduce --quick`` (which runs the demo): every documented figure within its
tolerance, and the demo's results.json has the fields it claims."""

import json
import math

import pytest

from fricjax.app.cli import main
from fricjax.app.reproduce import documented, stage_names


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    assert main(["reproduce", "--quick", "--no-progress", "--out", str(out)]) == 0
    return out


@pytest.mark.slow
def test_reproduce_quick_recomputes_every_documented_figure(reproduced, capsys):
    report = json.loads((reproduced / "figures.json").read_text())
    assert report["quick"] and report["stages_done"] == stage_names(quick=True)
    rows = {r["name"]: r for r in report["figures"]}
    quick = {n for n, d in documented().items() if d["quick"]}
    assert quick <= set(rows) and len(quick) >= 15
    bad = [r for r in rows.values() if not r["ok"]]
    assert not bad, bad
    assert "| `table2.pd.rms` |" in (reproduced / "figures.md").read_text()


@pytest.mark.slow
def test_demo_results_fields(reproduced):
    tmp_path = reproduced / "demo"
    saved = json.loads((tmp_path / "results.json").read_text())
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


#: The demo's 16-joint sweep (not a documented figure, printed by the demo) [rad]: sweep seed 0,
#: spread over sweep seeds 0..3 (benchmarks/figure_spreads.py, demo_sweep16.*). The documented
#: figures (Table II rows, the tuned rows, the held-out sweeps) are checked by
#: test_reproduce_quick_recomputes_every_documented_figure.
HEADLINE = {
    "sweep_median": {
        "pd": (2.47099e-4, 2.9e-6),
        "dob": (9.47380e-5, 2.7e-6),
        "proposed": (2.05291e-4, 1.4e-5),
        "fuzzy_ff": (4.09803e-5, 5.7e-6),
    },
}


def _assert_headline_figures(saved):
    for name, (value, spread) in HEADLINE["sweep_median"].items():
        assert saved["sweep"]["rms_median"][name] == pytest.approx(value, abs=spread), name
    assert saved["dob_sweep"]["chosen_cutoff_hz"] == 20.0
    # the README's sentences: proposed beats PD 3.6x with Table II's gains, not the DOB; tuned
    # by the same rules, the fuzzy feed-forward + DOB beats the strongest DOB 2.4x and the
    # paper's controller loses to it
    r = saved["rms"]
    assert r["pd"] / r["proposed"] == pytest.approx(3.59, abs=0.05)
    assert r["dob"] < r["proposed"]
    assert r["dob_tuned"] / r["fuzzy_ff_tuned"] == pytest.approx(2.41, abs=0.3)
    assert r["dob_tuned"] < r["proposed_tuned"]
