"""``fricjax reproduce``: recompute the documented figures of the built-in joint from the package.

The documented figures (README's table "What the demo measures" and its sentences) are stated
once, in ``fricjax/data/figures.json`` (:data:`DOCUMENTED`): each with its value, its tolerance
(the figure's measured spread, and how it was measured), the run that computes it (``quick``:
also in ``--quick``) and where the docs quote it. README's table is written from that file
(:func:`readme_table`, ``python -m fricjax.app.reproduce --write-docs``; tests/test_docs.py
fails when README.md differs from what it writes).

A run, in stages (each writes ``DIR/figures.json`` and ``DIR/figures.md`` when it ends, so an
interrupted run keeps what it finished):

1. ``demo``: :func:`fricjax.app.demo.run_demo` (Table II's gains, the calibration, the fair
   comparison v2's gains on the nominal joint over 5 noise seeds, the synthesized and the
   gradient-tuned proposed controller); ``--quick`` scores the shipped tuned gains, the full run
   retunes everything first (``demo --retune``: the fair comparison's Nelder-Mead tuning, the
   sampled synthesis, the gradient tuning; 14 to 17 minutes on 2 shared cores, measured), and
   then also the synthesis's calibration rounds (:func:`synthesis_figures`, docs/lmi.md);
2. ``seeds``: the fair comparison's seeds (Table II's gains tuned nominally, the starts of its
   tuning: shipped ``tuned_gains.json``, or the ones just retuned) on the nominal joint;
3. ``heldout``: the v2 robust gains (shipped, or just retuned) on 64 held-out +-20 % joints
   (sweep seed 0) - medians, 95th percentiles, P(beats the DOB), chatter over the bound;
4. ``sweep1000``: the gradient-tuned and the synthesized proposed controllers on 1000 +-20 %
   joints;
5. ``emps_design`` (full run only, about 10 minutes): ``fricjax identify`` of the EMPS log
   given as ``--emps PATH`` (``tests/data/emps/emps_estimation.csv`` of a source checkout: a
   third-party benchmark, not package data) and ``fricjax design`` of what it identified, the
   defaults (docs/your_joint.md, "One command: fricjax design"); skipped, with one line saying
   so, without ``--emps``;
6. ``bench`` (only with ``--bench``, full or quick run, 6 to 10 minutes on 2 shared cores):
   the benchmarks the docs quote (:data:`BENCHES`), each a fresh process of ``benchmarks/`` (a
   source checkout's; skipped with one line without it), their closing JSON lines turned into
   named figures (:func:`bench_figures`: ratios of two timings of one process where the docs
   can quote one; their tolerances are their spread over runs on the shared machine, so a
   figure outside it on another machine may say that the machine differs, not the code).

Output: ``{"figures": [{"name", "value", "documented", "tolerance", "where", "ok"}], "quick",
"seconds"}``; one line on stdout per figure outside its tolerance; exit 0 when the run finished,
whatever it found (the report says what disagrees).
"""

from __future__ import annotations

import json
import math
import re
import sys
import time
from importlib import resources
from pathlib import Path

from fricjax import formats
from fricjax import sweep as sw
from fricjax.app.cliargs import input_file, output_dir
from fricjax.app.demo import run_demo
from fricjax.app.reproduce_bench import (  # noqa: F401  (BENCHES, COMMON_P_ROWS, bench_json: reproduce's API)
    BENCHES,
    COMMON_P_ROWS,
    bench_figures,
    bench_json,
    benchmarks_dir,
    run_bench,
)
from fricjax.app.tuning_demo import GRADIENT_TUNED_PATH
from fricjax.compare import load_seeds, load_v2, score_heldout
from fricjax.controllers.serialize import controller_for, gains_from_dict
from fricjax.design.synthesize import controller_from_json
from fricjax.design_chain import DEFAULT_KINDS
from fricjax.io import write_atomic, write_json_atomic
from fricjax.metrics import score
from fricjax.plant import paper_joint
from fricjax.reference import paper_reference
from fricjax.simulate import simulate

#: The documented figures: ``{name: {"value", "tolerance", "spread", "quick", "where"}}``.
DOCUMENTED_FILE = "figures.json"


def documented() -> dict:
    """The documented figures, read from the package data (``fricjax/data/figures.json``)."""
    text = resources.files("fricjax").joinpath("data", DOCUMENTED_FILE).read_text()
    return json.loads(text)["figures"]


# -------------------------------------------------------------------------- what each stage gives


#: The fair comparison's controllers scored on the held-out joints (robust-tuned gains).
HELDOUT_NAMES = ("pd", "dob", "proposed", "fuzzy_ff", "fuzzy_ff_adaptive")


def demo_figures(r: dict) -> dict:
    """Figures of a :func:`fricjax.app.demo.run_demo` result ``r`` (RMS in rad)."""
    rms = r["rms"]
    return {
        "table2.pd.rms": rms["pd"],
        "table2.dob.rms": rms["dob"],
        "table2.proposed.rms": rms["proposed"],
        "table2.pd_over_proposed": rms["pd"] / rms["proposed"],
        "table2.dob_cutoff_hz": r["dob_sweep"]["chosen_cutoff_hz"],
        "calibration.pd_without_friction.rms": rms["pd_no_coulomb"],
        "calibration.pd_without_friction_over_pd": rms["pd_no_coulomb"] / rms["pd"],
        "v2.pd.rms": rms["pd_tuned"],
        "v2.dob.rms": rms["dob_tuned"],
        "v2.proposed.rms": rms["proposed_tuned"],
        "v2.fuzzy_ff.rms": rms["fuzzy_ff_tuned"],
        "v2.fuzzy_ff_adaptive.rms": rms["fuzzy_ff_adaptive_tuned"],
        **{f"v2.{k}.nominal_rms": rms[f"{k}_nominal_tuned"] for k in HELDOUT_NAMES},
        "synthesized.proposed.rms": rms["proposed_synthesized"],
        "gradient.proposed.rms": rms["proposed_gradient_tuned"],
    }


def synthesis_figures(syn: dict) -> dict:
    """Figures of the sampled synthesis's calibration (``run_demo``'s ``r["synthesis"]``, from
    the ``controller.json`` the full run's retune writes): per round ``i``, in the order run,
    the synthesis bound [N m] (round 0's is the chatter bound, an input), the chatter its
    ``K`` was predicted to give (the noise-only prediction) and the chatter simulated on the
    nominal joint [N m], and the RMS [rad]; the written ``K = (-k_p, -k_d)``'s ``k_p``
    [N m/rad] and ``k_d`` [N m s/rad]."""
    out = {}
    for i, rd in enumerate(syn["rounds"]):
        if i:
            out[f"synthesis.round{i}.bound"] = rd["synthesis_bound"]
        out[f"synthesis.round{i}.predicted_chatter"] = rd["predicted_chatter"]
        out[f"synthesis.round{i}.chatter"] = rd["chatter"]
        out[f"synthesis.round{i}.rms"] = rd["rms"]
    if syn.get("k_z") is not None:  # None: the synthesis found no controller
        ((kp, kd),) = syn["K"]
        out["synthesis.k_p"], out["synthesis.k_d"] = -kp, -kd
        out["synthesis.k_z"] = syn["k_z"]  # the outer grid's choice [N m/rad]
        out["synthesis.rho_max"] = syn["rho_max"]  # its certificate's largest spectral radius
    return out


def heldout_values(summary: dict) -> dict:
    """Figures of the held-out sweep's :func:`fricjax.sweep.summarize` dict (or of the
    ``"heldout"`` block :func:`fricjax.compare.heldout_figures` writes from it)."""
    c = summary["controllers"]
    out = {}
    for k in HELDOUT_NAMES:
        out[f"heldout.{k}.median"] = c[k]["rms_median"]
        out[f"heldout.{k}.p95"] = c[k]["rms_p95"]
        # shares stated as the larger side (a share of 3 joints in 64 spreads by a third of
        # itself): the joints within the chatter bound, the DOB's wins
        out[f"heldout.{k}.chatter_within_bound"] = 1.0 - c[k]["chatter_over_bound"]
    p = summary["p_beats_dob"]
    out["heldout.dob.p_beats_pd"] = 1.0 - p["pd"]
    out["heldout.dob.p_beats_proposed"] = 1.0 - p["proposed"]
    out["heldout.fuzzy_ff.p_beats_dob"] = p["fuzzy_ff"]
    out["heldout.fuzzy_ff_adaptive.p_beats_dob"] = p["fuzzy_ff_adaptive"]
    for k in ("dob", "proposed"):
        for q in ("median", "p95"):
            out[f"heldout.{k}_over_fuzzy_ff.{q}"] = c[k][f"rms_{q}"] / c["fuzzy_ff"][f"rms_{q}"]
    return out


def sweep1000_figures(summary: dict) -> dict:
    """Figures of the 1000-joint sweep of the gradient-tuned (``proposed``) and the synthesized
    proposed controller: RMS [rad] and chatter [N m], medians and 95th percentiles."""
    out = {}
    for key, name in (("proposed", "gradient"), ("synthesized", "synthesized")):
        c = summary["controllers"][key]
        out[f"sweep1000.{name}.median"] = c["rms_median"]
        out[f"sweep1000.{name}.p95"] = c["rms_p95"]
        out[f"sweep1000.{name}.chatter_median"] = c["chatter_median"]
        out[f"sweep1000.{name}.chatter_p95"] = c["chatter_p95"]
    return out


# -------------------------------------------------------------------------- the stages


def _stage_demo(out: Path, quick: bool, progress: bool, state: dict) -> dict:

    r = run_demo(out / "demo", retune=not quick, progress=progress)
    state["v2_path"] = r["tuned_v2"]["source"]
    # --quick re-simulates the shipped synthesis: its calibration rounds would be the shipped
    # file's, not recomputed, so they are figures of the full run only
    return demo_figures(r) if quick else {**demo_figures(r), **synthesis_figures(r["synthesis"])}


def _stage_heldout(out: Path, quick: bool, progress: bool, state: dict) -> dict:

    d = load_v2(state.get("v2_path"))
    if not quick:  # the retuning scored its gains on the held-out joints already, in this run
        return heldout_values(d["heldout"])
    s = d["settings"]
    ctrls = {n: d["controllers"][n]["robust"] for n in HELDOUT_NAMES}
    _, summary = score_heldout(ctrls, s["heldout_samples"], s["heldout_seed"], width=s["width"])
    return heldout_values(summary)


def _stage_sweep1000(out: Path, quick: bool, progress: bool, state: dict) -> dict:

    grad = GRADIENT_TUNED_PATH if quick else out / "demo" / "gradient_tuned.json"
    synth = (
        resources.files("fricjax") / "data" / "synthesized.json"
        if quick
        else out / "demo" / "controller.json"
    )
    ctrls = {}
    for name, path, kind in (("proposed", grad, "tuned"), ("synthesized", synth, "controller")):
        d = formats.read(kind, path)
        # the shipped synthesized.json is the record without its per-vertex matrices (as the
        # demo re-simulates it); a file of this run carries them and is checked
        shipped = quick and name == "synthesized"
        gains = gains_from_dict(d["controller"]) if shipped else controller_from_json(d)
        ctrls[name] = (controller_for(gains), gains)
    res = sw.run_sweep(ctrls, 1000, sw.default_spec(0.2), seed=0, progress=progress)
    return sweep1000_figures(sw.summarize(res))


def seeds_figures(scores: dict) -> dict:
    """Figures of the fair comparison's seeds (:func:`fricjax.compare.seed_gains`: Table II's
    gains tuned nominally), ``{name: Score}`` on the nominal joint at noise seed 0."""
    out = {}
    for k, sc in scores.items():
        out[f"seeds.{k}.rms"] = sc.rms
        out[f"seeds.{k}.chatter"] = sc.chatter
    return out


def _stage_seeds(out: Path, quick: bool, progress: bool, state: dict) -> dict:

    path = None if quick else out / "demo" / "tuned_gains.json"
    joint, ref = paper_joint(), paper_reference()
    scores = {}
    for k, g in load_seeds(path).items():
        scores[k] = score(simulate(joint, controller_for(g), g, ref))
    return seeds_figures(scores)


def emps_design_figures(d: dict) -> dict:
    """Figures of ``fricjax design``'s ``design.json`` dict ``d`` on EMPS: per kind its rank
    (1 = the lowest held-out median), held-out median / p95 RMS [m], chatter margin (bound /
    p95 chatter) and the share of held-out joints within the chatter bound (the larger side, as
    :func:`heldout_values`), the largest vertex radius of its certificate; P(dob beats
    fuzzy_ff) and its Wilson 95 % interval (the complement of the design's P(fuzzy_ff beats
    dob), the larger side); the chatter bound [N], the certificate's vertices, and what limits
    the best controller's error (its nominal RMS [m] and the RMS ratio with the velocity filter
    switched off). A kind that was not ranked gives no figures."""
    out = {"emps.design.chatter_bound": d["rules"]["chatter_bound"]}
    ranking = d.get("ranking", [])
    for k in DEFAULT_KINDS:  # the kinds fricjax design ranks by default
        if k not in ranking:
            continue
        e = d["kinds"][k]
        h = e["heldout"]
        out[f"emps.design.{k}.rank"] = float(ranking.index(k) + 1)
        out[f"emps.design.{k}.median"] = h["rms_median"]
        out[f"emps.design.{k}.p95"] = h["rms_p95"]
        out[f"emps.design.{k}.chatter_margin"] = h["chatter_margin"]
        out[f"emps.design.{k}.chatter_within_bound"] = 1.0 - h["chatter_over_bound"]
        out[f"emps.design.{k}.vertex_radius"] = e["certificate"]["largest_vertex_radius"]
        out["emps.design.certificate_vertices"] = float(e["certificate"]["n_vertices"])
    p = (d.get("p_beats_dob") or {}).get("fuzzy_ff")
    if p is not None:
        lo, hi = d["p_beats_dob_ci95"]["fuzzy_ff"]
        out["emps.design.dob.p_beats_fuzzy_ff"] = 1.0 - p
        out["emps.design.dob.p_beats_fuzzy_ff.ci_low"] = 1.0 - hi
        out["emps.design.dob.p_beats_fuzzy_ff.ci_high"] = 1.0 - lo
    lim = d.get("limits")
    if lim:
        out["emps.design.best.nominal_rms"] = lim["rms"]
        out["emps.design.best.filter_off_ratio"] = lim["switched_off"]["filter"]["ratio"]
    return out


def _cli(module, argv: list[str]) -> int:
    """Run one fricjax subcommand (``module``'s ``register`` and ``run``) as the command line
    would, its errors raised (``reproduce`` reports them)."""
    import argparse

    parser = argparse.ArgumentParser(prog="fricjax")
    module.register(parser.add_subparsers())
    args = parser.parse_args(argv)
    return args.func(args)


def _stage_emps_design(out: Path, quick: bool, progress: bool, state: dict) -> dict:

    from fricjax.app import design_cli, identify_cli

    log = state.get("emps")
    if log is None:
        print(
            "fricjax reproduce: emps_design skipped: no --emps PATH (the EMPS log, "
            "tests/data/emps/emps_estimation.csv of a source checkout)",
            file=sys.stderr,
        )
        return {}
    folder = out / "emps"
    folder.mkdir(parents=True, exist_ok=True)
    params = folder / "emps_params.json"
    argv = ["identify", str(log), "--position-unit", "m", "--effort-unit", "N"]
    _cli(identify_cli, [*argv, "--out", str(params), "--no-progress"])
    design = folder / "design"  # a rerun into the same --out overwrites its files
    _cli(design_cli, ["design", str(params), "--out", str(design)])
    return emps_design_figures(json.loads((design / "design.json").read_text()))


def _stage_bench(out: Path, quick: bool, progress: bool, state: dict) -> dict:

    folder = benchmarks_dir()
    if folder is None:
        print("fricjax reproduce: bench skipped: no benchmarks/ (a source checkout's)",
              file=sys.stderr)  # fmt: skip
        return {}
    got = {}
    for key, script, argv, env in BENCHES:
        got.update(run_bench(folder, key, script, argv, env, out))
    return got


#: ``(name, description, stage)`` in the order they run.
STAGES = (
    ("demo", "the demo's figures", _stage_demo),
    ("seeds", "the fair comparison's seeds", _stage_seeds),
    ("heldout", "64 held-out joints", _stage_heldout),
    ("sweep1000", "1000-joint sweep", _stage_sweep1000),
    ("emps_design", "fricjax design on EMPS", _stage_emps_design),
    ("bench", "the benchmarks the docs quote", _stage_bench),
)
#: Stages of the full run only (not in ``--quick``).
FULL_ONLY = ("emps_design",)
#: Stages run only when asked for (``--bench``, in a full or a quick run).
ON_REQUEST = ("bench",)


def stage_names(quick: bool, bench: bool = False) -> list[str]:
    """The stages a run does: all of :data:`STAGES`, less :data:`FULL_ONLY` with ``--quick``,
    less :data:`ON_REQUEST` without ``bench``."""
    return [s[0] for s in STAGES
            if not (quick and s[0] in FULL_ONLY) and (bench or s[0] not in ON_REQUEST)]  # fmt: skip


# -------------------------------------------------------------------------- the report


def compare(values: dict, docs: dict | None = None) -> list[dict]:
    """One row per documented figure computed so far: ``value`` against ``documented`` within
    ``tolerance`` (absolute, in the figure's unit)."""
    docs = documented() if docs is None else docs
    rows = []
    for name, d in docs.items():
        if name not in values:
            continue
        v = float(values[name])
        ok = math.isfinite(v) and abs(v - d["value"]) <= d["tolerance"]
        rows.append(
            {"name": name, "value": v, "documented": d["value"], "tolerance": d["tolerance"],
             "where": d["where"], "ok": bool(ok)}
        )  # fmt: skip
    return rows


def figures_md(rows: list[dict], quick: bool) -> str:
    """``figures.md``: the comparison as a Markdown table."""
    lines = [
        f"# fricjax reproduce{' --quick' if quick else ''}",
        "",
        "| figure | value | documented | tolerance | within | where |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        lines.append(
            f"| `{r['name']}` | {r['value']:.4g} | {r['documented']:.4g} | {r['tolerance']:.2g} "
            f"| {'yes' if r['ok'] else '**no**'} | {r['where']} |"
        )
    return "\n".join(lines) + "\n"


def _write(out: Path, rows: list[dict], quick: bool, t0: float, done: list[str]) -> None:
    write_json_atomic(
        out / "figures.json",
        {"figures": rows, "quick": quick, "stages_done": done,
         "seconds": time.perf_counter() - t0},
    )  # fmt: skip
    write_atomic(out / "figures.md", lambda tmp: Path(tmp).write_text(figures_md(rows, quick)))


def reproduce(out, *, quick: bool = False, progress: bool = True, stages=None,
              emps=None, bench: bool = False) -> list[dict]:  # fmt: skip
    """Run the stages (:func:`stage_names`, or those of them named in ``stages``), writing the
    report into ``out`` after each; ``emps``: the EMPS log of stage ``emps_design`` (None:
    that stage is skipped); ``bench``: run stage ``bench`` too (:data:`BENCHES`); returns the
    rows of :func:`compare`."""
    from tqdm import tqdm

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    docs = documented()
    t0 = time.perf_counter()
    values: dict = {}
    state: dict = {"emps": emps}
    done: list[str] = []
    names = stage_names(quick, bench)
    todo = [s for s in STAGES if s[0] in names and (stages is None or s[0] in stages)]
    bar = tqdm(todo, desc="fricjax reproduce", file=sys.stderr, disable=not progress)
    rows: list[dict] = []
    for name, desc, stage in bar:
        bar.set_postfix_str(desc)
        got = stage(out, quick, progress, state)
        values.update(got)
        if got:  # a stage skipped (emps_design without its log, bench without benchmarks/)
            # gives nothing
            done.append(name)
        rows = compare(values, docs)
        _write(out, rows, quick, t0, done)
    return rows


# -------------------------------------------------------------------------- README's table


def _fmt(x: float) -> str:
    """README's style: ``2.4e-4`` below 1e-3, two significant digits below 0.01, else three."""
    if 0 < abs(x) < 1e-3:
        m, e = f"{x:.1e}".split("e")
        return f"{m}e-{int(e[1:])}"
    return f"{x:.2g}" if abs(x) < 0.01 else f"{x:.3g}"


#: README's table: (row label, paper's figure, then figure names per column; None = empty).
README_ROWS = (
    ("PD (+ feed-forward when tuned)", "0.0125", "table2.pd.rms", "v2.pd.rms", "heldout.pd"),
    ("DOB (+ feed-forward when tuned; the strongest DOB)", "0.0013", "table2.dob.rms",
     "v2.dob.rms", "heldout.dob"),
    ("proposed (the paper's fuzzy observer)", "0.0006", "table2.proposed.rms", "v2.proposed.rms",
     "heldout.proposed"),
    ("proposed, K from the sampled-data synthesis", "", "synthesized.proposed.rms", None, None),
    ("proposed, `fricjax tune --method trust-region --starts 4` (nominal joint, every step "
     "frozen-vertex stable on the sampled loop)", "", None, "gradient.proposed.rms",
     "sweep1000.gradient"),
    ("fuzzy feed-forward + DOB (new)", "", None, "v2.fuzzy_ff.rms", "heldout.fuzzy_ff"),
)  # fmt: skip
README_BEGIN = "<!-- figures: written by `python -m fricjax.app.reproduce --write-docs` -->"
README_END = "<!-- /figures -->"


def readme_table(docs: dict | None = None) -> str:
    """README's table of the built-in joint's figures, from :func:`documented`."""
    docs = documented() if docs is None else docs

    def cell(name):
        return "" if name is None else _fmt(docs[name]["value"])

    def pair(prefix):
        if prefix is None:
            return ""
        if prefix.startswith("sweep1000"):
            return f"{cell(prefix + '.median')} / {cell(prefix + '.p95')} (1000 joints)"
        return f"{cell(prefix + '.median')} / {cell(prefix + '.p95')}"

    lines = [
        README_BEGIN,
        "| RMS tracking error [rad] | paper | Table II gains | tuned by the same rules (robust, "
        "median of 5 noise seeds) | held-out +-20 % joints: median / p95 |",
        "| --- | --- | --- | --- | --- |",
    ]
    for label, paper, t2, tuned, held in README_ROWS:
        tuned_cell = cell(tuned) + (" (one seed)" if tuned == "gradient.proposed.rms" else "")
        lines.append(f"| {label} | {paper} | {cell(t2)} | {tuned_cell} | {pair(held)} |")
    v = {n: d["value"] for n, d in docs.items()}
    n_heldout = 64  # the fair comparison's held-out joints (tuned_v2.json settings)
    lines += [
        "",
        "With Table II's gains the proposed controller beats PD "
        f"{v['table2.pd_over_proposed']:.1f}x but not the DOB. Tuned by the same procedure "
        "and budget, robustly over 8 training plants under the same chatter bound, the paper's "
        "controller loses to the strongest DOB on the held-out joints (the DOB beats it on "
        f"{100 * v['heldout.dob.p_beats_proposed']:.0f} % of them), while the fuzzy friction "
        "model driven by the reference as feed-forward, with a DOB on the residual, beats that "
        f"DOB on {round(n_heldout * v['heldout.fuzzy_ff.p_beats_dob'])} of {n_heldout} "
        f"held-out joints ({v['heldout.dob_over_fuzzy_ff.median']:.1f}x lower median). It "
        "holds the chatter bound on "
        f"{100 * v['heldout.fuzzy_ff.chatter_within_bound']:.0f} % of those joints (the target "
        "was 95 %). Every figure here is recomputed by `fricjax reproduce --quick` from the "
        "shipped gains, and from scratch, every tuning rerun, by `fricjax reproduce`, whose "
        "output the shipped gains are (names, values and tolerances: "
        "`fricjax/data/figures.json`).",
        README_END,
    ]
    return "\n".join(lines)


def write_readme(path) -> None:
    """Replace README's figures block (between :data:`README_BEGIN` and :data:`README_END`)."""

    path = Path(path)
    text = path.read_text()
    i, j = text.index(README_BEGIN), text.index(README_END) + len(README_END)
    new = text[:i] + readme_table() + text[j:]
    write_atomic(path, lambda tmp: Path(tmp).write_text(new))


# -------------------------------------------------------------------------- figures in the docs

#: A documented figure in any Markdown file: ``<!--fig:NAME-->2.82e-4<!--/fig-->`` (README's
#: style, :func:`_fmt`), ``<!--fig:NAME:.3g-->`` (a format spec), ``<!--fig:NAME:%-->`` (a
#: share in percent), ``<!--fig:NAME:1-%-->`` or ``<!--fig:NAME:1-.3f-->`` (its complement),
#: ``<!--fig:NAME:1/.2g-->`` (its reciprocal).
#: The comment is invisible where the Markdown is read; the text between is what
#: :func:`render_docs` writes from figures.json.
FIG = re.compile(r"<!--fig:([\w.]+)(?::([^>]*?))?-->(.*?)<!--/fig-->", re.S)


def render(value: float, spec: str | None) -> str:
    """The text of a figure: :func:`_fmt` without ``spec``, ``"%"`` a percentage without
    decimals (``"1-%"``: of the complement; ``"1-.3f"``: the complement in a format spec;
    ``"1/.2g"``: the reciprocal in a format spec), else
    Python's format spec (``.3g``: below 1e-3 in
    e-notation with as many digits, ``e-04`` written ``e-4``)."""
    if not spec:
        return _fmt(value)
    if spec == "%":
        return f"{100 * value:.0f} %"
    if spec.startswith("1-"):  # the complement: a share within a bound quoted as over it, P(a
        # beats b) from P(b beats a)
        return render(1.0 - value, spec[2:])
    if spec.startswith("1/"):  # the reciprocal: a ratio quoted the other way round
        return render(1.0 / value, spec[2:])
    text = format(value, spec)
    if spec.endswith("g") and 0 < abs(value) < 1e-3:  # the docs write 2.32e-4, not 0.000232
        digits = int(spec.strip(".g") or 6)
        text = format(value, f".{digits - 1}e")
    if "e" in text:
        m, e = text.split("e")
        text = f"{m}e{int(e)}"
    return text


def render_docs(text: str, docs: dict | None = None) -> str:
    """``text`` with every :data:`FIG` marker's content written from figures.json; a marker
    naming no documented figure raises KeyError (the name)."""
    docs = documented() if docs is None else docs

    def one(m):
        name, spec = m.group(1), m.group(2)
        head = f"<!--fig:{name}{':' + spec if spec else ''}-->"
        return f"{head}{render(docs[name]['value'], spec)}<!--/fig-->"

    return FIG.sub(one, text)


def doc_files(root) -> list[Path]:
    """README.md and docs/*.md under ``root`` (the files whose figures figures.json holds)."""
    root = Path(root)
    return [root / "README.md", *sorted((root / "docs").glob("*.md"))]


def write_docs(root) -> list[Path]:
    """Rewrite README's table and every figure marker of the docs under ``root``; returns the
    files that changed (atomic writes)."""

    write_readme(Path(root) / "README.md")
    changed = []
    for path in doc_files(root):
        old = path.read_text()
        new = render_docs(old)
        if new != old:
            write_atomic(path, lambda tmp, new=new: Path(tmp).write_text(new))
            changed.append(path)
    return changed


# -------------------------------------------------------------------------- the command


def register(subparsers) -> None:
    """Add the ``reproduce`` subcommand to ``subparsers``."""

    p = subparsers.add_parser(
        "reproduce",
        help="recompute the documented figures of the built-in joint and compare them",
        description="Recompute every documented figure of the built-in joint (README's table and "
        "its sentences) from the package alone and compare each with its documented value "
        "within its tolerance (the figure's measured spread). --quick scores the shipped tuned "
        "gains (every simulation, sweep and held-out score recomputed; 1 to 3 minutes on 2 "
        "cores); without it every tuning is rerun first (about 15 minutes), and the shipped "
        "gains are what that run computes; with --emps (full run only) fricjax design on the "
        "EMPS log too (about 10 minutes more); with --bench (either run) the benchmarks the "
        "docs quote too, their speed figures compared within their measured spread.",
    )
    p.add_argument("--out", type=output_dir, default="fricjax-reproduce",
                   help="output folder: figures.json, figures.md, the demo's files (default "
                   "fricjax-reproduce/)")  # fmt: skip
    p.add_argument("--quick", action="store_true",
                   help="score the shipped tuned gains instead of retuning")  # fmt: skip
    p.add_argument("--emps", type=input_file, metavar="LOG.csv",
                   help="the EMPS log (tests/data/emps/emps_estimation.csv of a source "
                   "checkout): the full run also identifies it and runs fricjax design on it, "
                   "the figures of docs/your_joint.md (about 10 minutes; without it that stage "
                   "is skipped; ignored with --quick)")  # fmt: skip
    p.add_argument("--bench", action="store_true",
                   help="also run the benchmarks the docs quote (benchmarks/ of a source "
                   "checkout: bench_sweep, bench_lmi, bench_cli --identify, bench_tune's "
                   "nominal problem, bench_common_p; their figures in docs/performance.md, "
                   "docs/lmi.md and docs/tune.md; 6 to 10 minutes on 2 "
                   "shared cores; skipped with one line without benchmarks/)")  # fmt: skip
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args) -> int:
    """``fricjax reproduce``: run, then one line per figure outside its tolerance."""
    rows = reproduce(
        args.out, quick=args.quick, progress=not args.no_progress, emps=args.emps, bench=args.bench
    )
    bad = [r for r in rows if not r["ok"]]
    for r in bad:
        print(
            f"{r['name']}: {r['value']:.4g}, documented {r['documented']:.4g} +- "
            f"{r['tolerance']:.2g} ({r['where']})"
        )
    print(
        f"fricjax reproduce: {len(rows) - len(bad)} of {len(rows)} figures within their "
        f"tolerance; {Path(args.out) / 'figures.md'}"
    )
    return 0


if __name__ == "__main__":  # python -m fricjax.app.reproduce --write-docs [ROOT]
    if sys.argv[1:2] == ["--write-docs"]:
        for f in write_docs(sys.argv[2] if len(sys.argv) > 2 else "."):
            print(f"wrote {f}")
