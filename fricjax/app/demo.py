"""``fricjax demo``: the paper's experiment (Table I) on the built-in joint, in simulation.

The demo is a list of steps (:data:`STEPS`), each a function ``step(ctx) -> None`` that reads
and extends the shared :class:`Context` (runs, figures, results); to add a row or a section,
append a step. Steps, in order:

1. ``table2``: PD, DOB and the proposed controller with Table II's gains; the DOB's cut-off is
   the best of a documented sweep (:data:`DOB_SWEEP_HZ`) under the same chatter bound;
2. ``calibration``: PD on the joint without Coulomb/Stribeck friction (friction must dominate);
3. ``tuned``: the fair comparison v2 (:mod:`fricjax.compare`): PD and DOB with their
   feed-forward, the paper's controller, the fuzzy feed-forward compensator and its adaptive
   variant, each tuned nominally and robustly by one procedure; gains from the shipped
   ``fricjax/data/tuned_v2.json`` (or recomputed into the output folder with ``--retune``, tens of
   minutes on 2 cores), scored on the nominal joint over several noise seeds; writes
   ``controllers.json`` (every robust-tuned controller, the format ``fricjax sweep`` reads);
4. ``synthesized``: the proposed controller with the LMI's ``K`` (:mod:`fricjax.design.synthesize`);
5. ``plots``: Fig. 6, Fig. 7, friction estimates, Stribeck vs fuzzy, memberships.

Over 500 lines: the demo is one list of steps (Table I, the figures, the fair comparison, the
sweep), each short; splitting it would scatter one command.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from fricjax import formats
from fricjax.app.cliargs import output_dir
from fricjax.app.drive_cli import add_drive_args
from fricjax.app.tuning_demo import demo_step
from fricjax.compare import TUNED_V2_PATH, load_v2, retune_v2, score_seeds
from fricjax.controllers.dob_control import dob
from fricjax.controllers.fuzzy_observer import proposed
from fricjax.controllers.presets import TABLE2_PD, table2_dob, table2_proposed
from fricjax.controllers.serialize import controller_for, gains_from_dict, gains_to_dict
from fricjax.design.loop_model import state_feedback_gain
from fricjax.design.sampled_model import default_box
from fricjax.design.synthesize import sampled_to_json, synthesize_sampled_controller
from fricjax.drivespec import apply_drive, load_drive
from fricjax.errors import ParameterError, message
from fricjax.friction import steady_state
from fricjax.fuzzy import fuzzy_steady_state, memberships
from fricjax.io import save_figure_atomic, to_jsonable
from fricjax.metrics import default_chatter_bound, score
from fricjax.plant import paper_joint, without_coulomb
from fricjax.reference import paper_reference
from fricjax.simulate import simulate
from fricjax.sweep.plots import plot_sweep
from fricjax.sweep.runner import run_sweep
from fricjax.sweep.statistics import summarize

#: Table I of the paper [rad] and its ratios.
PAPER_TABLE1 = {"pd": 0.0125, "dob": 0.0013, "proposed": 0.0006}
PAPER_RATIOS = {"pd/proposed": 20.8, "dob/proposed": 2.2}
#: Q-filter cut-offs [Hz] swept for the DOB with Table II's PD gains (order 2).
DOB_SWEEP_HZ = (2.0, 5.0, 10.0, 15.0, 20.0, 30.0, 40.0, 60.0)


class Context:
    """State shared by the demo steps."""

    def __init__(self, out: Path, retune: bool, progress):

        self.out = out
        self.retune = retune
        self.progress = progress
        self.joint = paper_joint()
        self.reference = paper_reference()
        self.runs: dict[str, Any] = {}  # name -> Trajectory
        self.gains: dict[str, Any] = {}
        self.results: dict[str, Any] = {
            "rms": {},
            "chatter": {},
            "ratios": {},
            "paper": {"rms": PAPER_TABLE1, "ratios": PAPER_RATIOS},
            "notes": {},
        }

    def run(self, name, gains, **kw):
        """Simulate ``gains`` on the joint, record RMS and chatter under ``name``."""

        ctrl = kw.pop("controller", None) or controller_for(gains)
        traj = simulate(kw.pop("joint", self.joint), ctrl, gains, self.reference, **kw)
        s = score(traj)
        self.runs[name] = traj
        self.gains[name] = gains
        self.results["rms"][name] = s.rms
        self.results["chatter"][name] = s.chatter
        if s.diverged:
            self.results["notes"][name] = "diverged"
        return traj, s


def step_table2(ctx: Context) -> None:
    """Demo step 1: PD, the DOB cut-off sweep and the proposed controller with Table II's gains."""

    j = ctx.joint
    ctx.run("pd", TABLE2_PD)
    ctx.run("proposed", table2_proposed(j))
    bound = default_chatter_bound(j)
    sweep = []
    for fc in DOB_SWEEP_HZ:
        g = table2_dob(j, cutoff=fc)
        s = score(simulate(j, dob(2), g, ctx.reference))
        sweep.append(
            {
                "cutoff_hz": fc,
                "rms": s.rms,
                "chatter": s.chatter,
                "ok": (not s.diverged) and s.chatter <= bound,
            }
        )
    ok = [r for r in sweep if r["ok"]]
    best = min(ok or sweep, key=lambda r: r["rms"])
    ctx.results["dob_sweep"] = {
        "order": 2,
        "chatter_bound": bound,
        "runs": sweep,
        "chosen_cutoff_hz": best["cutoff_hz"],
    }
    ctx.run("dob", table2_dob(j, cutoff=best["cutoff_hz"]))
    # The literal reading of eq. 12 (tau* = +k_z z_hat): the observer diverges.
    lit = simulate(j, proposed("literal"), table2_proposed(j), ctx.reference)

    ctx.results["literal_reading"] = {
        "max_abs_z_hat": float(np.max(np.abs(lit.aux.z_hat))),
        "saturated_fraction": float(lit.status.saturated_fraction),
    }


def step_calibration(ctx: Context) -> None:
    """Demo step 2: PD on the joint without Coulomb/Stribeck friction (friction must dominate)."""

    _, s = ctx.run("pd_no_coulomb", TABLE2_PD, joint=without_coulomb(ctx.joint))
    ctx.results["calibration"] = {
        "pd_no_coulomb": s.rms,
        "ratio_pd_to_no_coulomb": ctx.results["rms"]["pd"] / s.rms,
    }
    del ctx.runs["pd_no_coulomb"]


#: The tuned controllers of the fair comparison v2, in the table's order (``dob``: the strongest
#: DOB order on the training plants).
TUNED_V2 = ("pd", "dob", "proposed", "fuzzy_ff", "fuzzy_ff_adaptive")


def step_tuned(ctx: Context) -> None:
    """Demo step 3: the fair comparison v2 (shipped gains, or ``--retune`` into ``ctx.out``).

    Every controller's robust- and nominal-tuned gains run on the nominal joint over the noise
    seeds of the settings (one vmapped run per controller); ``rms.<name>_tuned`` is the
    robust-tuned gains' median over those seeds (``<name>_nominal_tuned`` the nominal-tuned
    ones'), and ``results["tuned_v2"]`` holds every seed, the spread and the held-out sweep
    figures recorded with the gains. ``controllers.json`` holds every robust-tuned controller.
    """

    path = TUNED_V2_PATH
    if ctx.retune:
        path = Path(ctx.out) / "tuned_v2.json"
        retune_v2(ctx.joint, path, progress=ctx.progress)
    d = load_v2(path)
    seeds = tuple(d["settings"]["score_seeds"])
    table = {}
    ctx.v2_controllers = {}
    for name in TUNED_V2:
        e = d["controllers"].get(name)
        if e is None:
            continue
        (c, g_rob), (_, g_nom) = e["robust"], e["nominal"]
        sc = score_seeds(ctx.joint, c, [g_rob, g_nom], ctx.reference, seeds)
        for i, mode in enumerate(("robust", "nominal")):
            key = f"{name}_tuned" if mode == "robust" else f"{name}_nominal_tuned"
            ctx.results["rms"][key] = sc[i]["median"]
            ctx.results["chatter"][key] = sc[i]["chatter_median"]
        ctx.gains[f"{name}_tuned"] = g_rob
        ctx.v2_controllers[name] = (c, g_rob)
        table[name] = {
            "order": e.get("order"),
            "from": e.get("from"),
            "robust": sc[0],
            "nominal": sc[1],
            "heldout": d.get("heldout", {}).get("controllers", {}).get(name),
            "p_beats_dob": d.get("heldout", {}).get("p_beats_dob", {}).get(name),
            "p_beats_dob_ci95": d.get("heldout", {}).get("p_beats_dob_ci95", {}).get(name),
        }
    ctx.results["tuned_v2"] = {
        "source": str(path),
        "settings": d["settings"],
        "chatter_bound": d["chatter_bound"],
        "heldout_samples": d.get("heldout", {}).get("n_samples"),
        "heldout_seed": d.get("heldout", {}).get("seed"),
        "controllers": table,
    }
    ctx.results["tuning"] = d["settings"]
    formats.write(
        "controllers",
        Path(ctx.out) / "controllers.json",
        {
            "about": "every robust-tuned controller of the demo's fair comparison v2; "
            "run `fricjax sweep controllers.json --samples N`",
            "controllers": {
                n: gains_to_dict(g, order=d["controllers"][n].get("order"))
                for n, (_, g) in ctx.v2_controllers.items()
            },
        },
    )


def step_synthesized(ctx: Context) -> None:
    """Demo step 4: the proposed controller with the sampled-data synthesis's ``K``
    (:func:`fricjax.design.synthesize.synthesize_sampled_controller`, the +-20 % box).

    The synthesis takes minutes, so the demo re-simulates the shipped result
    (``fricjax/data/synthesized.json``: ``fricjax synthesize`` on the built-in joint, without the
    per-vertex matrices); ``--retune`` recomputes it and writes ``controller.json`` (with the
    whole certificate) into the output folder."""

    if ctx.retune:
        box = default_box()
        res, gs, report = synthesize_sampled_controller(
            ctx.joint, kind="proposed", box=box, reference=ctx.reference
        )
        d = sampled_to_json(res, gs, report, kind="proposed", joint_name="paper_joint", box=box)
        formats.write("controller", Path(ctx.out) / "controller.json", d)
        source = str(Path(ctx.out) / "controller.json")
    else:
        d = formats.read("controller", resources.files("fricjax") / "data" / "synthesized.json")
        source = "fricjax/data/synthesized.json (shipped; --retune recomputes)"
    s = d["sampled"]
    gs = None if d["controller"] is None else gains_from_dict(d["controller"])
    ctx.results["synthesis"] = {
        "model": "sampled",
        "source": source,
        "status": s["status"],
        "binding": s["binding"],
        "K": s["K"],
        "k_z": None if gs is None else float(gs.k_z),
        "K_table2": state_feedback_gain(table2_proposed(ctx.joint)).ravel().tolist(),
        "box": d["model"]["box"],
        "rho_max": s["rho_max"],
        "predicted_chatter": s["predicted_chatter"],
        "excluded_nodes": s["info"].get("unstabilizable_nodes"),
        "rounds": d["simulated"]["rounds"],
    }
    if gs is not None:
        ctx.run("proposed_synthesized", gs)
    else:
        ctx.results["rms"]["proposed_synthesized"] = None
        ctx.results["notes"]["proposed_synthesized"] = f"synthesis {s['status']}: {s['binding']}"


def step_plots(ctx: Context) -> None:
    """Demo step 5: Fig. 6, Fig. 7, friction estimates, Stribeck vs fuzzy, memberships."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = ctx.out
    r = ctx.reference
    t = np.asarray(r.t)
    rev = t[1:][np.diff(np.sign(np.asarray(r.qd))) != 0]
    rev = rev[rev >= 0.5]
    files = []

    def save(fig, name):
        files.append(str(save_figure_atomic(fig, out / name, dpi=110)))
        plt.close(fig)

    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.plot(t, r.q, "k--", label="reference")
    for name in ("pd", "proposed"):
        ax.plot(t, ctx.runs[name].q_link, label=f"{name} (Table II)")
    ax.set(xlabel="t [s]", ylabel="position [rad]", title="Fig. 6: reference and position")
    ax.legend()
    save(fig, "fig6_position.png")

    fig, axs = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for ax, name in zip(axs, ("pd", "dob", "proposed")):
        tr = ctx.runs[name]
        ax.plot(t, np.asarray(tr.q) - np.asarray(tr.q_ref), lw=0.8)
        for x in rev:
            ax.axvline(x, color="r", lw=0.5, ls=":")
        ax.set(ylabel="e [rad]", title=f"{name}: RMS {ctx.results['rms'][name]:.3g} rad")
    axs[-1].set_xlabel("t [s] (red: velocity reversals)")
    fig.suptitle("Fig. 7: tracking errors, Table II gains")
    fig.tight_layout()
    save(fig, "fig7_errors.png")

    fig, ax = plt.subplots(figsize=(8, 3.5))
    tp = ctx.runs["proposed"]
    ax.plot(t, tp.friction, "k", lw=1, label="true friction")
    ax.plot(t, tp.aux.friction_hat, lw=0.8, label="proposed: sigma0 z_hat + d0 v")
    ax.plot(t, ctx.runs["dob"].aux.d_hat, lw=0.8, label="DOB: d_hat")
    ax.set(xlabel="t [s]", ylabel="N m", title="estimated vs true friction (Table II gains)")
    ax.legend()
    save(fig, "friction_estimate.png")

    fz = ctx.gains["proposed"].fuzzy
    v = np.linspace(-0.6, 0.6, 2001)
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(v, steady_state(ctx.joint.friction, v), "k", label="joint (LuGre steady state)")
    ax.plot(v, fuzzy_steady_state(fz, v), "--", label="fuzzy model, eq. 9 steady state")
    ax.plot(fz.nodes, steady_state(ctx.joint.friction, np.asarray(fz.nodes)), "o", label="nodes")
    ax.set(xlabel="v [rad/s]", ylabel="F [N m]", title="Stribeck curve vs fuzzy model")
    ax.legend()
    save(fig, "stribeck_vs_fuzzy.png")

    fig, ax = plt.subplots(figsize=(6, 3.5))
    mu = np.asarray(memberships(fz.nodes, v, fz.membership))
    ax.plot(v, mu)
    ax.set(xlabel="v [rad/s]", ylabel="mu_i(v)", title="membership functions")
    save(fig, "memberships.png")
    ctx.results["figures"] = files


def _gradient_tuned(ctx: Context) -> None:
    """Demo step: the proposed controller with observer gains tuned by :mod:`fricjax.tune`
    (row ``proposed_gradient_tuned``, plot ``tuning_history.png``)."""

    demo_step(ctx)


#: Samples of the demo's Monte Carlo sweep (``fricjax sweep`` runs larger ones).
DEMO_SWEEP_SAMPLES = 16


def step_sweep(ctx: Context) -> None:
    """Demo step: a small Monte Carlo sweep (default +/-20 % spec) of the tuned controllers
    (v2, robust-tuned); writes ``sweep.png`` and the summary into ``results["sweep"]``."""

    controllers = getattr(ctx, "v2_controllers", None) or {
        n.removesuffix("_tuned"): (controller_for(ctx.gains[n]), ctx.gains[n])
        for n in ("pd_tuned", "dob_tuned", "proposed_tuned")
        if n in ctx.gains
    }
    result = run_sweep(
        controllers,
        DEMO_SWEEP_SAMPLES,
        joint=ctx.joint,
        reference=ctx.reference,
        seed=0,
        progress=False,
    )
    summary = summarize(result)
    ctx.results["sweep"] = {
        "samples": DEMO_SWEEP_SAMPLES,
        "controllers": "tuned gains",
        "rms_median": {k: v["rms_median"] for k, v in summary["controllers"].items()},
        "rms_p95": {k: v["rms_p95"] for k, v in summary["controllers"].items()},
        "p_proposed_beats_dob": summary.get("p_proposed_beats_dob"),
        "p_beats_dob": summary.get("p_beats_dob"),
        "chatter_over_bound": {
            k: v["chatter_over_bound"] for k, v in summary["controllers"].items()
        },
    }
    fig = plot_sweep(result)
    save_figure_atomic(fig, ctx.out / "sweep.png", dpi=110)
    import matplotlib.pyplot as plt

    plt.close(fig)
    ctx.results.setdefault("figures", []).append(str(ctx.out / "sweep.png"))


#: The demo, in order: (name, description for the progress bar, step).
STEPS: list[tuple[str, str, Callable[[Context], None]]] = [
    ("table2", "Table II gains (PD, DOB sweep, proposed)", step_table2),
    ("calibration", "PD without Coulomb/Stribeck friction", step_calibration),
    ("tuned", "tuned controllers", step_tuned),
    ("synthesized", "LMI synthesis", step_synthesized),
    ("plots", "plots", step_plots),
    ("gradient_tuned", "gradient-tuned observer gains", _gradient_tuned),
    ("sweep", f"Monte Carlo sweep ({DEMO_SWEEP_SAMPLES} joints)", step_sweep),
]


def _ratios(rms: dict) -> dict:
    def ratio(a, b):
        return rms[a] / rms[b] if rms.get(a) and rms.get(b) else None

    return {
        "pd/proposed": ratio("pd", "proposed"),
        "dob/proposed": ratio("dob", "proposed"),
        "pd_tuned/proposed_tuned": ratio("pd_tuned", "proposed_tuned"),
        "dob_tuned/proposed_tuned": ratio("dob_tuned", "proposed_tuned"),
    }


def run_demo(out="fricjax-demo", *, retune=False, progress=True, drive=None) -> dict:
    """Run every step of :data:`STEPS`; write ``results.json`` and the plots to ``out``.
    ``drive``: a :class:`fricjax.drivespec.DriveSpec` replacing the built-in joint's drive."""
    from tqdm import tqdm

    out = Path(out)
    t0 = time.perf_counter()
    bar = tqdm(STEPS, desc="fricjax demo", file=sys.stderr, disable=not progress)
    ctx = Context(out, retune, None)
    if drive is not None:
        ctx.joint = apply_drive(ctx.joint, drive)
        ctx.results["drive"] = drive._asdict()
    for _name, desc, step in bar:
        bar.set_postfix_str(desc)
        step(ctx)
    ctx.results["ratios"] = _ratios(ctx.results["rms"])
    ctx.results["chatter_bound"] = ctx.results.get("dob_sweep", {}).get("chatter_bound")
    ctx.results["seconds"] = time.perf_counter() - t0
    formats.write("demo_results", out / "results.json", ctx.results)
    return ctx.results


_V2_LABELS = {
    "pd": "PD + FF",
    "dob": "DOB + FF",
    "proposed": "paper's controller",
    "fuzzy_ff": "fuzzy FF + DOB",
    "fuzzy_ff_adaptive": "fuzzy FF + DOB, adapt.",
}


def _format_v2(v2) -> list[str]:
    """The fair comparison v2 table (``results["tuned_v2"]``)."""
    if not v2:
        return []
    st = v2["settings"]

    def spread(d):
        return f"{d['median']:8.2e} [{d['min']:.2e}..{d['max']:.2e}]"

    n_seeds = len(st["score_seeds"])
    lines = [
        "",
        f"Fair comparison v2: Nelder-Mead on log-gains, {st['budget']} evaluations from "
        f"{len(st['starts'])} starts; robust = {st['n_train']} training plants (nominal + "
        f"{st['n_train'] - 1} drawn at seed {st['train_seed']}), chatter bound "
        f"{v2['chatter_bound']:g} N m on every one",
        f"nominal joint: median [min..max] over {n_seeds} noise seeds; held-out: "
        f"{v2.get('heldout_samples')} sweep joints +/-{100 * st['width']:g} % (seed "
        f"{v2.get('heldout_seed')}), robust-tuned gains",
        f"{'controller':24s}{'nominal-tuned, nominal':>32s}{'robust-tuned, nominal':>32s}"
        f"{'held-out med':>13s}{'p95':>9s}{'>bound':>7s}  P(beats DOB) [95% CI]",
    ]
    for name, e in v2["controllers"].items():
        label = _V2_LABELS.get(name, name)
        if name == "dob" and e.get("from"):
            label += f" (order {e.get('order')})"
        h = e.get("heldout") or {}
        p, ci = e.get("p_beats_dob"), e.get("p_beats_dob_ci95")
        pb = "" if p is None else f"  {p:.2f} [{ci[0]:.2f}, {ci[1]:.2f}]"
        held = (
            f"{h['rms_median']:13.2e}{h['rms_p95']:9.2e}{h['chatter_over_bound']:7.0%}"
            if h
            else f"{'n/a':>13s}{'':9s}{'':7s}"
        )
        lines.append(
            f"{label:24s}  {spread(e['nominal']):30s}  {spread(e['robust']):30s}{held}{pb}"
        )
    return lines


def format_table(res: dict) -> str:
    """Table I side by side with the paper's figures, then the fair comparison."""
    rms, ch = res["rms"], res["chatter"]

    def f(x):
        return "      n/a" if x is None else f"{x:9.2e}"

    lines = [
        "Table I: RMS tracking error [rad] on the built-in joint, scored over [0.5, 10.5] s",
        "(chatter: RMS of the torque's sample-to-sample change [N m])",
        f"{'controller':24s}{'paper':>8s}{'Table II':>11s}{'chatter':>10s}"
        f"{'tuned v2':>11s}{'chatter':>10s}   (tuned v2: robust-tuned, median over seeds)",
    ]
    for k, label in (("pd", "PD"), ("dob", "DOB"), ("proposed", "proposed (LMI based)")):
        lines.append(
            f"{label:24s}{PAPER_TABLE1[k]:8.4f}  {f(rms.get(k))} {f(ch.get(k))}  "
            f"{f(rms.get(k + '_tuned'))} {f(ch.get(k + '_tuned'))}"
        )
    extra = (
        ("proposed_synthesized", "proposed, LMI K"),
        ("proposed_gradient_tuned", "proposed, gradient-tuned"),
    )
    for k, label in extra:
        if k in rms:
            lines.append(f"{label:24s}{'':8s}  {f(rms.get(k))} {f(ch.get(k))}")
    r = res["ratios"]

    def g(x):
        return "n/a" if x is None else f"{x:.2f}"

    lines += [
        f"ratios PD/proposed: paper 20.8, Table II {g(r['pd/proposed'])}, tuned "
        f"{g(r['pd_tuned/proposed_tuned'])}",
        f"ratios DOB/proposed: paper 2.2, Table II {g(r['dob/proposed'])}, tuned "
        f"{g(r['dob_tuned/proposed_tuned'])}",
        f"DOB cut-off (sweep): {res['dob_sweep']['chosen_cutoff_hz']:g} Hz; chatter bound "
        f"{res['chatter_bound']:g} N m; PD without Coulomb/Stribeck "
        f"{res['calibration']['pd_no_coulomb']:.3g} rad",
    ]
    lines += _format_v2(res.get("tuned_v2"))
    sw = res.get("sweep")
    if sw:
        med = ", ".join(f"{k} {v:.3g}" for k, v in sw["rms_median"].items())
        p = sw["p_proposed_beats_dob"]
        lines.append(
            f"Monte Carlo sweep ({sw['samples']} joints, +/-20 %, tuned gains): median "
            f"RMS {med} rad; P(proposed beats DOB) = {g(p)}"
        )
    return "\n".join(lines)


def register(subparsers) -> None:
    """Add the ``demo`` subcommand to ``subparsers``."""

    p = subparsers.add_parser("demo", help="run the paper's experiment on the built-in joint")
    p.add_argument(
        "--out",
        type=output_dir,
        default="fricjax-demo",
        help="output folder (default fricjax-demo/)",
    )
    p.add_argument("--json", action="store_true", help="print results JSON instead of the table")
    p.add_argument(
        "--retune",
        action="store_true",
        help="recompute the fair comparison v2 into --out/tuned_v2.json (tens of minutes)",
    )

    add_drive_args(p, reference=False)
    p.set_defaults(func=run)


def run(args) -> int:
    """Run the demo for parsed ``args``; print Table I; returns 0."""

    drive = None
    if args.drive:
        drive = load_drive(args.drive)
        if drive.kind != "revolute" or abs(drive.dt - 1e-3) > 1e-9:
            raise ParameterError(
                message(
                    "--drive",
                    "a revolute drive at 1 kHz (the demo's joint and reference)",
                    f"{drive.kind} at dt {drive.dt:g} s",
                    "use `fricjax sweep PARAMS.json --drive` for your own axis",
                )
            )
    res = run_demo(args.out, retune=args.retune, drive=drive)
    if args.json:
        json.dump(to_jsonable(res), sys.stdout)
        print()
    else:
        print(format_table(res))
        print(f"results and plots in {args.out}/ ({res['seconds']:.0f} s)")
    return 0
