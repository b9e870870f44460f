"""``fricjax design`` (issue 24 item 6): every kind synthesized, tuned robustly and certified
under the same rules, one held-out sweep, design.json / report.md; bad input refused in one line
before any work; Ctrl-C keeps what is done."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from fricjax import formats
from fricjax.app.cli import main

UNSEEN = Path(__file__).parent / "data" / "unseen"


def test_unknown_kind_is_a_usage_error(tmp_path, capsys):
    assert main(["design", "--kinds", "pd,lqr", "--out", str(tmp_path / "d")]) == 2
    err = capsys.readouterr().err
    assert "--kinds" in err and "lqr" in err and "Traceback" not in err
    assert not (tmp_path / "d" / "design.json").exists()


def test_fuzzy_ff_without_a_fuzzy_model_names_the_field(tmp_path, capsys):
    d = json.loads((UNSEEN / "light_params.json").read_text())
    del d["fuzzy"]
    params = tmp_path / "params.json"
    params.write_text(json.dumps(d))
    argv = ["design", str(params), "--kinds", "pd,fuzzy_ff", "--out", str(tmp_path / "d")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "PARAMS.fuzzy" in err and "fuzzy_ff" in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "d" / "design.json").exists()  # refused before any work


def test_report_names_what_each_certificate_proves():
    from fricjax.design_report import render

    entry = {
        "status": "tuned",
        "certified": "certified-pd.json",
        "certificate": {"kind": "frozen-vertex stability", "largest_vertex_radius": 0.99,
                        "n_vertices": 10, "nodes": [0.1, 0.5], "excluded_nodes": [0.0]},
        "heldout": {"rms_median": 2e-6, "rms_p95": 3e-6, "chatter_p95": 2.0,
                    "chatter_margin": 1.45, "chatter_over_bound": 0.02,
                    "saturated_fraction": 0.0, "diverged_fraction": 0.0},
    }  # fmt: skip
    common = {**entry, "certificate": {**entry["certificate"], "kind": "common P"}}
    d = {
        "joint": "j",
        "kind_of_joint": "prismatic",
        "rules": {"chatter_bound": 2.9, "box": {"inertia": 0.2}, "reference": "r"},
        "settings": {"plants": 8, "seconds_per_kind": 90, "method": "trust-region"},
        "kinds": {"pd": entry, "dob": common},
        "ranking": ["pd", "dob"],
        "heldout": {"n_samples": 4, "seed": 7},
        "p_best_beats_dob": 0.75,
        "p_best_beats_dob_ci95": [0.3, 0.95],
        "limits": {"controller": "pd", "rms": 2e-6, "limit": "filter",
                   "switched_off": {"friction": {"rms": 2e-6, "ratio": 1.0},
                                    "chatter": {"rms": 1.8e-6, "ratio": 0.9},
                                    "filter": {"rms": 1e-6, "ratio": 0.5}}},
    }  # fmt: skip
    text = render(d)
    assert "not the blend or switching" in text and "every blend and switching" in text
    assert "[m]" in text and "P(pd beats dob) = 0.750" in text
    assert "velocity filter switched off (ratio 0.5)" in text


def _check_design(out: Path, kinds) -> dict:
    """design.json's schema, every ranked controller's certificate with numpy alone, the
    ranking by held-out median."""
    from fricjax.plainjson import verify_sampled

    d = formats.read("design", out / "design.json")
    assert set(d["kinds"]) == set(kinds)
    ranked = d["ranking"]
    assert ranked, d["kinds"]
    med = [d["kinds"][k]["heldout"]["rms_median"] for k in ranked]
    assert med == sorted(med)
    for k in ranked:
        e = d["kinds"][k]
        assert e["status"] == "tuned"
        v = verify_sampled(str(out / e["certified"]))
        assert v["ok"], (k, v["reasons"])
        assert v["certificate"] in ("frozen-vertex stability", "common")
        assert e["certificate"]["largest_vertex_radius"] < 1
        assert e["certificate"]["n_vertices"] == v["n_vertices"]
        h = e["heldout"]
        assert h["chatter_margin"] == pytest.approx(d["rules"]["chatter_bound"] / h["chatter_p95"])
        for f in ("controller", "tuned"):
            assert (out / e[f]).exists()
        tuned = formats.read("tuned", out / e["tuned"])
        # the search never accepts a worse cost (RMS with the chatter penalty)
        assert tuned["cost_final"] <= tuned["cost_initial"]
    return d


@pytest.mark.slow  # ~3-4 min on 2 shared cores: two syntheses, one tuning, a sweep
def test_design_on_the_builtin_joint(tmp_path, capsys):
    """pd and dob on the built-in joint with a tiny budget: the PD is synthesized, tuned,
    certified and ranked; the DOB's synthesis is infeasible under the built-in 0.002 N m bound
    (least predicted chatter 0.0036 N m) and is recorded with the nearest feasible request,
    not a crash."""
    out = tmp_path / "d"
    argv = ["design", "--kinds", "pd,dob", "--budget", "10", "--samples", "6"]
    argv += ["--duration", "3", "--plants", "2", "--out", str(out)]
    assert main(argv) == 0
    cap = capsys.readouterr()
    assert "fricjax design: pd: synthesized" in cap.err and "held-out sweep" in cap.err
    d = _check_design(out, ("pd", "dob"))
    assert d["ranking"] == ["pd"]
    dob = d["kinds"]["dob"]
    assert dob["status"] == "infeasible" and "chatter bound" in dob["reason"]
    assert dob["nearest_feasible"]["chatter_bound"] > d["rules"]["chatter_bound"]
    assert d["stages"][-2:] == ["heldout sweep", "limits"]
    lim = d["limits"]
    least = min(lim["switched_off"], key=lambda n: lim["switched_off"][n]["ratio"])
    assert lim["limit"] == (least if lim["switched_off"][least]["ratio"] < 0.95 else None)
    report = (out / "report.md").read_text()
    assert "| 1 | pd |" in report and "nearest feasible request" in report
    assert (out / "ecdf.png").stat().st_size > 1000


@pytest.mark.slow  # ~1-2 min: waits for the first stage
def test_ctrl_c_exits_130_keeping_what_is_done(tmp_path):
    out = tmp_path / "d"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    argv = [sys.executable, "-m", "fricjax", "design", "--kinds", "pd,proposed"]
    argv += ["--budget", "600", "--duration", "3", "--plants", "2", "--out", str(out)]
    p = subprocess.Popen(argv, env=env, stderr=subprocess.PIPE, text=True)
    t0 = time.monotonic()
    while time.monotonic() - t0 < 900:
        if (out / "design.json").exists():
            break
        time.sleep(1.0)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    assert "Traceback" not in err
    d = formats.read("design", out / "design.json")  # complete, valid: written atomically
    assert d["stages"][0] == "synthesize pd" and d["kinds"]["pd"]["status"] != "pending"
    assert not [f for f in os.listdir(out) if f.endswith(".tmp") or f.startswith(".")]
