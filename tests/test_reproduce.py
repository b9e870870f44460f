"""``fricjax reproduce``'s parts that need no long run: the documented figures file, the
comparison, README's generated table. (The run itself: tests/test_demo.py, slow.)"""

from pathlib import Path

import pytest

from fricjax.app import reproduce as rp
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
        **rp.demo_figures(fake),
        **rp.heldout_values(summary),
        **rp.sweep1000_figures({"controllers": c}),
        **rp.seeds_figures({k: Score(1.0, 1.0, False, 0.0) for k in ("pd", "dob", "proposed")}),
    }
    assert set(docs) == set(computed)
    for name, d in docs.items():
        assert d["tolerance"] >= 0 and d["spread"] and d["where"], name
        # issue 26: no tolerance wider than a quarter of its figure
        assert d["tolerance"] <= 0.25 * abs(d["value"]), (name, d["tolerance"], d["value"])
    assert sum(d["quick"] for d in docs.values()) >= 15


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
