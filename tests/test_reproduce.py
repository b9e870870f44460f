"""``fricjax reproduce``'s parts that need no long run: the documented figures file, the
comparison, README's generated table. (The run itself: tests/test_demo.py, slow.)"""

import json
from pathlib import Path

import pytest

from fricjax.app import reproduce as rp
from fricjax.errors import NoAnswerError
from fricjax.metrics import Score

ROOT = Path(__file__).resolve().parents[1]


def test_readme_table_is_what_the_generator_writes():
    text = (ROOT / "README.md").read_text()
    i, j = text.index(rp.README_BEGIN), text.index(rp.README_END) + len(rp.README_END)
    assert text[i:j] == rp.readme_table(), "run: python -m fricjax.app.reproduce --write-docs"


def test_every_figure_marker_of_the_docs_says_what_figures_json_holds():
    """README.md and docs/*.md: each ``<!--fig:NAME-->`` marker names a documented figure and
    shows its value as :func:`render` writes it (``python -m fricjax.app.reproduce
    --write-docs`` rewrites them)."""
    docs = rp.documented()
    seen = 0
    for path in rp.doc_files(ROOT):
        text = path.read_text()
        for m in rp.FIG.finditer(text):
            assert m.group(1) in docs, f"{path.name}: unknown figure {m.group(1)}"
            seen += 1
        assert rp.render_docs(text, docs) == text, f"{path.name}: run --write-docs"
    assert seen >= 10


def test_render_writes_the_docs_styles():
    assert rp.render(2.8234e-4, None) == "2.8e-4"
    assert rp.render(2.8234e-4, ".3g") == "2.82e-4"
    assert rp.render(0.953, "%") == "95 %" and rp.render(0.891, "1-%") == "11 %"
    assert rp.render(0.94, "1-.3f") == "0.060" and rp.render(0.11177, "1/.2g") == "8.9"
    assert rp.render(0.01262, ".4g") == "0.01262" and rp.render(1.075e-4, ".3g") == "1.07e-4"
    text = "a <!--fig:x:.2f-->9.99<!--/fig--> b"
    assert rp.render_docs(text, {"x": {"value": 1.234}}) == "a <!--fig:x:.2f-->1.23<!--/fig--> b"


def test_every_documented_figure_is_computed_by_a_stage_and_states_its_spread():
    docs = rp.documented()
    tuned = [f"{k}{m}" for k in rp.HELDOUT_NAMES for m in ("_tuned", "_nominal_tuned")]
    fake = {"rms": {k: 1.0 for k in ("pd", "dob", "proposed", "pd_no_coulomb",
            "proposed_synthesized", "proposed_gradient_tuned", *tuned)},
            "dob_sweep": {"chosen_cutoff_hz": 20.0}}  # fmt: skip
    c = {k: {"rms_median": 1.0, "rms_p95": 2.0, "chatter_over_bound": 0.1, "chatter_median": 1.0,
             "chatter_p95": 2.0}
         for k in (*rp.HELDOUT_NAMES, "synthesized")}  # fmt: skip
    summary = {"controllers": c, "p_beats_dob": {k: 0.5 for k in rp.HELDOUT_NAMES if k != "dob"}}
    computed = {
        **canned_bench_figures(),
        **rp.synthesis_figures(shipped_synthesis()),
        **rp.emps_design_figures(fake_design()),
        **rp.demo_figures(fake),
        **rp.heldout_values(summary),
        **rp.sweep1000_figures({"controllers": c}),
        **rp.seeds_figures({k: Score(1.0, 1.0, False, 0.0) for k in ("pd", "dob", "proposed")}),
    }
    assert set(docs) <= set(computed)
    # the EMPS stage also computes figures that spread over 25 % of themselves between runs
    # (fuzzy_ff's tuning: docs/your_joint.md), left out of figures.json; every other is in it
    assert {n for n in computed if not n.startswith("emps.")} <= set(docs)
    for name, d in docs.items():
        assert d["tolerance"] >= 0 and d["spread"] and d["where"], name
        # issue 26: no tolerance wider than a quarter of its figure
        assert d["tolerance"] <= 0.25 * abs(d["value"]), (name, d["tolerance"], d["value"])
    assert sum(d["quick"] for d in docs.values()) >= 15


def shipped_synthesis() -> dict:
    """``run_demo``'s ``r["synthesis"]`` fields the calibration figures read, from the shipped
    synthesized.json (the demo reads the same file without ``--retune``)."""
    d = json.loads((ROOT / "fricjax" / "data" / "synthesized.json").read_text())
    return {"rounds": d["simulated"]["rounds"], "K": d["sampled"]["K"],
            "k_z": d["controller"]["k_z"], "rho_max": d["sampled"]["rho_max"]}  # fmt: skip


def test_synthesis_figures_read_every_calibration_round():
    """Round 0's bound is the chatter bound (an input, no figure); every later round's bound,
    each round's simulated chatter and RMS, and the written K's gains (positive: K = -(k_p,
    k_d)) are figures of the full run; docs/lmi.md quotes them."""
    syn = shipped_synthesis()
    f = rp.synthesis_figures(syn)
    n = len(syn["rounds"])
    assert n >= 2 and "synthesis.round0.bound" not in f
    assert f[f"synthesis.round{n - 1}.bound"] == syn["rounds"][-1]["synthesis_bound"]
    assert f["synthesis.k_p"] > 0 and f["synthesis.k_d"] > 0
    assert f["synthesis.k_p"] == -syn["K"][0][0]
    none = rp.synthesis_figures({**syn, "k_z": None, "K": None})  # no controller found
    assert "synthesis.k_p" not in none and "synthesis.round2.rms" in none
    assert len(f) == 4 * n - 1 + 4 and 0 < f["synthesis.rho_max"] < 1
    docs = {k: d for k, d in rp.documented().items() if k.startswith("synthesis.")}
    quoted = {m.group(1) for m in rp.FIG.finditer((ROOT / "docs" / "lmi.md").read_text())}
    assert docs and set(docs) <= quoted and not any(d["quick"] for d in docs.values())


BENCH_DATA = ROOT / "tests" / "data" / "bench"


def canned_bench_figures() -> dict:
    """:func:`fricjax.app.reproduce.bench_figures` of the canned closing lines in
    tests/data/bench/ (one run of stage ``bench``), each behind a line of other output."""
    out = {}
    for key, *_ in rp.BENCHES:
        stdout = f"progress {key}\n{(BENCH_DATA / f'{key}.json').read_text()}"
        out.update(rp.bench_figures(key, rp.bench_json(stdout)))
    return out


def test_bench_stage_turns_the_benchmarks_json_lines_into_figures():
    """Stage ``bench``: only with ``--bench``; each benchmark's last JSON line (not an earlier
    one, not a line of text) gives its named figures, ratios computed from the two timings of
    the one process; every documented ``bench.*`` figure comes from it, is not a ``--quick``
    figure (the slow test does not run the benchmarks) and says how its spread was measured
    (under the load of the shared machine)."""
    assert "bench" not in rp.stage_names(quick=True) and "bench" not in rp.stage_names(False)
    assert rp.stage_names(quick=True, bench=True)[-1] == "bench"
    assert rp.bench_json('{"a": 1}\ntext\n{"a": 2, "b": 3}\n') == {"a": 2, "b": 3}
    with pytest.raises(ValueError, match="no JSON line"):
        rp.bench_json("Traceback ...\nSystemExit\n")
    with pytest.raises(KeyError):
        rp.bench_figures("no-such-benchmark", {})
    f = canned_bench_figures()
    sweep = json.loads((BENCH_DATA / "sweep.json").read_text())
    assert f["bench.sweep.run_share"] == pytest.approx(sweep["run_s"] / sweep["wall_s"])
    assert 0 < f["bench.sweep.run_share"] < 1
    lmi = json.loads((BENCH_DATA / "lmi.json").read_text())
    assert f["bench.lmi.cold_over_resolve"] == pytest.approx(lmi["cold_ms"] / lmi["resolve_ms"])
    assert f["bench.lmi.cold_over_resolve"] == pytest.approx(lmi["speedup"], abs=0.01)
    assert f["bench.lmi.barrier_decided"] == 0.0
    ident = json.loads((BENCH_DATA / "identify.json").read_text())
    assert f["bench.identify.warm_cpu_s"] == ident["this_warm_cpu_s"]  # not the wall time
    tune = json.loads((BENCH_DATA / "tune.json").read_text())["nominal"]["runs"][0]
    assert f["bench.tune.nominal.nm_final"] == tune["nm_final"] != tune["cma_final"]
    assert "bench.tune.nominal.best_final" not in f  # the race's result spreads too far
    cp = json.loads((BENCH_DATA / "common_p.json").read_text())["rows"]
    assert set(cp) == set(rp.COMMON_P_ROWS)  # every row of the bench has its figures
    for row, name in rp.COMMON_P_ROWS.items():
        frac = f[f"bench.common_p.{name}.box_fraction"]
        assert frac == cp[row]["box_fraction"] and (32 * frac).is_integer()  # bisection step
        assert f[f"bench.common_p.{name}.box_percent"] == pytest.approx(20 * frac)
        assert f[f"bench.common_p.{name}.largest_radius"] == cp[row]["largest_radius"]
        assert f[f"bench.common_p.{name}.dropped_nodes"] == len(cp[row]["dropped_for_common"])
    assert f["bench.common_p.proposed_v2.largest_radius"] > 1  # tuned without a certificate
    bench = {n: d for n, d in rp.documented().items() if n.startswith("bench.")}
    assert bench and set(bench) <= set(f)
    for n, d in bench.items():
        assert not d["quick"] and "load" in d["spread"], n


def test_reproduce_bench_compares_every_bench_figure(tmp_path, monkeypatch, capsys):
    """``reproduce(..., bench=True)`` with stand-in benchmarks printing the canned lines: the
    stage runs each of :data:`BENCHES`, and every documented ``bench.*`` figure gets a row
    (within its tolerance: the canned run is one of those its spread was measured on); without
    ``benchmarks/`` the stage is skipped with one line."""
    folder = tmp_path / "benchmarks"
    folder.mkdir()
    for key, script, *_ in rp.BENCHES:
        line = (BENCH_DATA / f"{key}.json").read_text().strip()
        (folder / script).write_text(f"import sys\nprint(sys.argv[1:])\nprint({line!r})\n")
    monkeypatch.setattr(rp, "benchmarks_dir", lambda: folder)
    out = tmp_path / "out"
    rows = rp.reproduce(out, quick=True, progress=False, stages=["bench"], bench=True)
    bench = {n for n in rp.documented() if n.startswith("bench.")}
    assert {r["name"] for r in rows} == bench and all(r["ok"] for r in rows)
    report = json.loads((out / "figures.json").read_text())
    assert report["stages_done"] == ["bench"]
    assert "--samples" in (out / "bench" / "sweep.txt").read_text()  # its arguments passed
    monkeypatch.setattr(rp, "benchmarks_dir", lambda: None)
    assert rp._stage_bench(out, True, False, {}) == {}
    assert "bench skipped: no benchmarks/" in capsys.readouterr().err


def test_bench_stage_runs_a_benchmark_and_reads_its_last_line(tmp_path):
    """:func:`run_bench` runs a script of the folder as a fresh process, keeps its output and
    turns its last JSON line into figures; a failing script raises with its stderr."""
    folder = tmp_path / "benchmarks"
    folder.mkdir()
    line = (BENCH_DATA / "sweep.json").read_text().strip()
    (folder / "ok.py").write_text(f"print('working')\nprint({line!r})\n")
    (folder / "bad.py").write_text("import sys\nsys.exit('it broke')\n")
    f = rp.run_bench(folder, "sweep", "ok.py", (), {}, tmp_path)
    assert f["bench.sweep.run_share"] == pytest.approx(
        json.loads(line)["run_s"] / json.loads(line)["wall_s"]
    )
    assert "working" in (tmp_path / "bench" / "sweep.txt").read_text()
    with pytest.raises(NoAnswerError, match="it broke"):
        rp.run_bench(folder, "sweep", "bad.py", (), {}, tmp_path)


def fake_design() -> dict:
    """A design.json dict as ``fricjax design`` writes it (the fields the EMPS stage reads)."""
    h = {"rms_median": 1.0, "rms_p95": 2.0, "chatter_margin": 1.0, "chatter_over_bound": 0.1}
    cert = {"largest_vertex_radius": 0.99, "n_vertices": 10}
    return {"rules": {"chatter_bound": 2.9}, "ranking": ["dob", "fuzzy_ff", "pd", "proposed"],
            "kinds": {k: {"heldout": h, "certificate": cert} for k in rp.DEFAULT_KINDS},
            "p_beats_dob": {"fuzzy_ff": 0.25}, "p_beats_dob_ci95": {"fuzzy_ff": [0.2, 0.3]},
            "limits": {"rms": 1.0, "switched_off": {"filter": {"ratio": 0.9}}}}  # fmt: skip


def test_emps_design_stage_is_full_run_only_and_its_figures_are_in_your_joint_md(capsys):
    """The EMPS design stage (about 10 minutes) is not in --quick, is skipped with one line
    without --emps, reads P(dob beats fuzzy_ff) as the complement of the design's P(fuzzy_ff
    beats dob), and every documented EMPS figure is quoted in docs/your_joint.md."""
    assert "emps_design" not in rp.stage_names(quick=True)
    assert rp.stage_names(quick=False)[-1] == "emps_design"
    assert rp._stage_emps_design(Path("."), False, False, {"emps": None}) == {}
    assert "emps_design skipped: no --emps" in capsys.readouterr().err
    f = rp.emps_design_figures(fake_design())
    assert f["emps.design.dob.rank"] == 1 and f["emps.design.proposed.rank"] == 4
    assert f["emps.design.dob.p_beats_fuzzy_ff"] == 0.75
    lo, hi = (
        f["emps.design.dob.p_beats_fuzzy_ff.ci_low"],
        f["emps.design.dob.p_beats_fuzzy_ff.ci_high"],
    )
    assert (lo, hi) == pytest.approx((0.7, 0.8))
    emps = {n for n, d in rp.documented().items() if n.startswith("emps.")}
    assert emps and not any(rp.documented()[n]["quick"] for n in emps)
    quoted = {m.group(1) for m in rp.FIG.finditer((ROOT / "docs" / "your_joint.md").read_text())}
    assert emps <= quoted, emps - quoted


def test_compare_flags_a_figure_outside_its_tolerance():
    docs = {"a": {"value": 1.0, "tolerance": 0.1, "where": "x"},
            "b": {"value": 2.0, "tolerance": 0.0, "where": "y"}}  # fmt: skip
    rows = {r["name"]: r for r in rp.compare({"a": 1.05, "b": 2.0 + 1e-12}, docs)}
    assert rows["a"]["ok"] and not rows["b"]["ok"]
    assert not rp.compare({"a": float("nan")}, docs)[0]["ok"]
    assert rp.compare({}, docs) == []  # a stage not run yet: no row
    md = rp.figures_md(list(rows.values()), quick=True)
    assert "| `b` | 2 | 2 |" in md and "**no**" in md


@pytest.mark.parametrize("x, text", [(2.4388e-4, "2.4e-4"), (9.59e-5, "9.6e-5"),
                                     (0.0126211, "0.0126"), (0.00154795, "0.0015")])  # fmt: skip
def test_readme_number_format(x, text):
    assert rp._fmt(x) == text
