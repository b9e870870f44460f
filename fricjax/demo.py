"""``fricjax demo``: the paper's experiment (Table I) on the built-in joint, in simulation.

The demo is a list of steps (:data:`STEPS`), each a function ``step(ctx) -> None`` that reads
and extends the shared :class:`Context` (runs, figures, results); to add a row or a section,
append a step. Steps, in order:

1. ``table2``: PD, DOB and the proposed controller with Table II's gains; the DOB's cut-off is
   the best of a documented sweep (:data:`DOB_SWEEP_HZ`) under the same chatter bound;
2. ``calibration``: PD on the joint without Coulomb/Stribeck friction (friction must dominate);
3. ``tuned``: the three controllers tuned alike (:mod:`fricjax.compare`); gains from the cached
   preset ``fricjax/data/tuned_gains.json``, or recomputed with ``--retune`` (several minutes);
4. ``synthesized``: the proposed controller with the LMI's ``K`` (:mod:`fricjax.synthesize`);
5. ``plots``: Fig. 6, Fig. 7, friction estimates, Stribeck vs fuzzy, memberships.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

#: Table I of the paper [rad] and its ratios.
PAPER_TABLE1 = {"pd": 0.0125, "dob": 0.0013, "proposed": 0.0006}
PAPER_RATIOS = {"pd/proposed": 20.8, "dob/proposed": 2.2}
#: Q-filter cut-offs [Hz] swept for the DOB with Table II's PD gains (order 2).
DOB_SWEEP_HZ = (2.0, 5.0, 10.0, 15.0, 20.0, 30.0, 40.0, 60.0)


class Context:
    """State shared by the demo steps."""

    def __init__(self, out: Path, retune: bool, progress):
        from fricjax.plant import paper_joint
        from fricjax.reference import paper_reference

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
        from fricjax.compare import score
        from fricjax.control import controller_for
        from fricjax.simulate import simulate

        traj = simulate(
            kw.pop("joint", self.joint), controller_for(gains), gains, self.reference, **kw
        )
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
    from fricjax.compare import default_chatter_bound, score
    from fricjax.control import TABLE2_PD, dob, proposed, table2_dob, table2_proposed
    from fricjax.simulate import simulate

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
    import numpy as np

    ctx.results["literal_reading"] = {
        "max_abs_z_hat": float(np.max(np.abs(lit.aux.z_hat))),
        "saturated_fraction": float(lit.status.saturated_fraction),
    }


def step_calibration(ctx: Context) -> None:
    """Demo step 2: PD on the joint without Coulomb/Stribeck friction (friction must dominate)."""
    from fricjax.control import TABLE2_PD
    from fricjax.plant import without_coulomb

    _, s = ctx.run("pd_no_coulomb", TABLE2_PD, joint=without_coulomb(ctx.joint))
    ctx.results["calibration"] = {
        "pd_no_coulomb": s.rms,
        "ratio_pd_to_no_coulomb": ctx.results["rms"]["pd"] / s.rms,
    }
    del ctx.runs["pd_no_coulomb"]


def step_tuned(ctx: Context) -> None:
    """Demo step 3: the three controllers tuned alike (cached gains, or ``--retune``)."""
    from fricjax.compare import TUNED_GAINS_PATH, fair_comparison, load_tuned, save_tuned

    if ctx.retune:
        res = fair_comparison(ctx.joint, ctx.reference, progress=ctx.progress)
        save_tuned(TUNED_GAINS_PATH, res)
    gains, settings = load_tuned()
    ctx.results["tuning"] = settings
    for name in ("pd", "dob", "proposed"):
        ctx.run(f"{name}_tuned", gains[name])
    # A different noise seed than the one tuned on: does the ranking hold?
    import jax

    from fricjax.compare import score
    from fricjax.control import controller_for
    from fricjax.simulate import simulate

    ctx.results["tuned_other_seed"] = {
        name: score(
            simulate(
                ctx.joint,
                controller_for(gains[name]),
                gains[name],
                ctx.reference,
                key=jax.random.PRNGKey(1),
            )
        ).rms
        for name in ("pd", "dob", "proposed")
    }


def step_synthesized(ctx: Context) -> None:
    """Demo step 4: the proposed controller with the LMI's ``K``."""
    import numpy as np

    from fricjax.control import table2_proposed
    from fricjax.loop_model import state_feedback_gain
    from fricjax.synthesize import builtin_params, synthesize_controller

    fz, inertia, box = builtin_params()
    res, _, gs = synthesize_controller(fz, inertia, box)
    ctx.results["synthesis"] = {
        "status": res.status,
        "gamma": float(res.gamma),
        "K": np.asarray(res.K).ravel().tolist(),
        "K_table2": state_feedback_gain(table2_proposed(ctx.joint)).ravel().tolist(),
        "dsigma0": box[0],
        "dd0": box[1],
        "friction_model": "exogenous",
    }
    if gs is not None:
        ctx.run("proposed_synthesized", gs)
    else:
        ctx.results["rms"]["proposed_synthesized"] = None
        ctx.results["notes"]["proposed_synthesized"] = f"synthesis {res.status}"


def step_plots(ctx: Context) -> None:
    """Demo step 5: Fig. 6, Fig. 7, friction estimates, Stribeck vs fuzzy, memberships."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from fricjax.friction import steady_state
    from fricjax.fuzzy import fuzzy_steady_state, memberships
    from fricjax.io import save_figure_atomic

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
    from fricjax.tune.tuner import demo_step

    demo_step(ctx)


#: Samples of the demo's Monte Carlo sweep (``fricjax sweep`` runs larger ones).
DEMO_SWEEP_SAMPLES = 16


def step_sweep(ctx: Context) -> None:
    """Demo step: a small Monte Carlo sweep (default +/-20 % spec) of the three tuned
    controllers; writes ``sweep.png`` and the summary into ``results["sweep"]``."""
    from fricjax.control import controller_for
    from fricjax.io import save_figure_atomic
    from fricjax.tune.sweep import plot_sweep, run_sweep, summarize

    names = [n for n in ("pd_tuned", "dob_tuned", "proposed_tuned") if n in ctx.gains]
    controllers = {
        n.removesuffix("_tuned"): (controller_for(ctx.gains[n]), ctx.gains[n]) for n in names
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

    from fricjax.io import write_json_atomic

    out = Path(out)
    t0 = time.perf_counter()
    bar = tqdm(STEPS, desc="fricjax demo", file=sys.stderr, disable=not progress)
    ctx = Context(out, retune, None)
    if drive is not None:
        from fricjax.drivespec import apply_drive

        ctx.joint = apply_drive(ctx.joint, drive)
        ctx.results["drive"] = drive._asdict()
    for _name, desc, step in bar:
        bar.set_postfix_str(desc)
        step(ctx)
    ctx.results["ratios"] = _ratios(ctx.results["rms"])
    ctx.results["chatter_bound"] = ctx.results.get("dob_sweep", {}).get("chatter_bound")
    ctx.results["seconds"] = time.perf_counter() - t0
    write_json_atomic(out / "results.json", ctx.results)
    return ctx.results


def format_table(res: dict) -> str:
    """Table I side by side with the paper's figures, then the fair comparison."""
    rms, ch = res["rms"], res["chatter"]

    def f(x):
        return "      n/a" if x is None else f"{x:9.2e}"

    lines = [
        "Table I: RMS tracking error [rad] on the built-in joint, scored over [0.5, 10.5] s",
        "(chatter: RMS of the torque's sample-to-sample change [N m])",
        f"{'controller':24s}{'paper':>8s}{'Table II':>11s}{'chatter':>10s}"
        f"{'tuned':>11s}{'chatter':>10s}",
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
    from fricjax.cliargs import output_dir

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
        help="recompute the tuned gains (fair comparison, several minutes)",
    )
    from fricjax.drive_cli import add_drive_args

    add_drive_args(p, reference=False)
    p.set_defaults(func=run)


def run(args) -> int:
    """Run the demo for parsed ``args``; print Table I; returns 0."""
    from fricjax.io import to_jsonable

    drive = None
    if args.drive:
        from fricjax.drivespec import load_drive
        from fricjax.errors import ParameterError, message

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
