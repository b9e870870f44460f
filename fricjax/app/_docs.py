"""Generate docs/cli.md from the command-line parser, so the reference cannot drift.

``python -m fricjax.app._docs`` rewrites ``docs/cli.md``; ``python -m fricjax.app._docs --check``
exits 1
if the committed file differs from what the parser gives (``tests/test_docs.py`` runs the same
comparison). Arguments, defaults and help texts come from :func:`fricjax.app.cli.build_parser`;
what each subcommand reads and writes, and its exit codes, from :data:`IO` below, and a
subcommand of the parser without an entry there is an error, so a new subcommand cannot go
undocumented.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from fricjax.app.cli import EXIT_CODES, build_parser
from fricjax.controllers import registry
from fricjax.controllers.presets import nominal_of
from fricjax.io import write_atomic
from fricjax.plant import paper_joint

#: Per subcommand: what it reads, what it writes, and exit codes beyond EXIT_CODES.
IO: dict[str, dict[str, object]] = {
    "demo": {
        "inputs": "nothing: the built-in joint `fricjax.plant.paper_joint()` and the paper's "
        "reference; the tuned gains shipped in `fricjax/data/tuned_v2.json` (the fair "
        "comparison, `fricjax.compare`; `--retune` recomputes it, and its seeds "
        "`tuned_gains.json`, into `--out`, never into the package).",
        "outputs": "in `--out`: `results.json` (RMS, chatter, ratios, DOB cut-off sweep, "
        "calibration, synthesis, `tuned_v2`), `controllers.json` (every tuned controller, the "
        "format `fricjax sweep` reads; with `--retune` also `tuned_v2.json`) and the figures "
        "`fig6_position.png`, `fig7_errors.png`, "
        "`friction_estimate.png`, `stribeck_vs_fuzzy.png`, `memberships.png`; Table I on "
        "stdout (or the results JSON with `--json`).",
    },
    "reproduce": {
        "inputs": "nothing: the package's documented figures (`fricjax/data/figures.json`: "
        "value, tolerance, how the tolerance was measured, where the docs quote it) and its "
        "shipped tuned gains (`--quick`) or a retuning from scratch (without it); with "
        "`--bench`, the `benchmarks/` folder of the source checkout it is imported from.",
        "outputs": 'in `--out`: `figures.json` (`{"figures": [{name, value, documented, '
        'tolerance, where, ok}], "quick", "stages_done", "seconds"}`, written after '
        "each stage, so Ctrl-C keeps what is done), `figures.md` and the demo's files in "
        "`demo/` (with `--bench`, each benchmark's output in `bench/`); one line on stdout "
        "per figure outside its tolerance, then a summary line.",
    },
    "identify": {
        "inputs": "`LOG`: a CSV with a header row or an NPZ with columns `t` [s], `q` [rad or "
        "m], `tau` [N m or N] and optionally `qd` (docs/identify.md, docs/your_joint.md).",
        "outputs": "a params JSON (`fricjax.params/1`, docs/formats.md) in `--out`, or on "
        "stdout; diagnostic PNG plots in `--plots DIR`.",
    },
    "experiment": {
        "inputs": "nothing: the options give the joint's speeds and travel.",
        "outputs": "`--out`: the reference (CSV or NPZ) with columns `t, q_ref, qd_ref, "
        "qdd_ref` and `q, tau` empty, to fill with the measured position and commanded "
        "effort and pass to `fricjax identify` (docs/identify.md); one summary line on stdout.",
    },
    "synthesize": {
        "inputs": "`params` (optional): a params JSON from `fricjax identify`; without it the "
        "built-in joint.",
        "outputs": "`--out` (default `controller.json`): the LMI certificate and the gains of "
        "the proposed controller (docs/formats.md); one status line on stdout.",
        "exit": (
            (
                "3",
                "the solver returned no verified certificate (the file is written, "
                "with its `status` and no gains)",
            ),
        ),
    },
    "tune": {
        "inputs": "`PARAMS.json` from `fricjax identify` (optional: the built-in joint when "
        "omitted); `--resume` with the `--checkpoint` file of an interrupted run of the same "
        "problem.",
        "outputs": "`--out tuned.json`: the tuned gains (readable by `fricjax sweep`), "
        "`rms_initial`, `rms_final` and `history` (one entry per accepted, LMI-certified "
        "iterate); the checkpoint after every iteration, removed after a successful run "
        "unless `--checkpoint` was given (docs/tune.md, docs/formats.md).",
        "exit": (
            (
                "3",
                "a start outside the LMI-feasible set that restoration could not certify",
            ),
        ),
    },
    "sweep": {
        "inputs": "`CONTROLLER.json`: from `fricjax synthesize` or `fricjax tune` (optional "
        "`pd` / `dob` entries); `--spec SPEC.json`: the distributions (docs/sweep.md).",
        "outputs": "in `--out`: `samples.csv`, `summary.json`, `sweep.png` (docs/sweep.md, "
        "docs/formats.md); the median and p95 RMS per controller on stdout.",
    },
    "design": {
        "inputs": "`PARAMS.json` from `fricjax identify` (optional: the built-in joint when "
        "omitted), with its drive and the log's `q_ref` (or `--drive`, `--reference`).",
        "outputs": "in `--out`: `design.json` (`fricjax.design/1`, rewritten after every stage, "
        "so Ctrl-C keeps what is done; docs/formats.md), `report.md`, `ecdf.png` and per kind "
        "`controller-KIND.json`, `tuned-KIND.json`, `certified-KIND.json`; a progress line per "
        "stage on stderr, the ranking on stdout (docs/your_joint.md).",
        "exit": (("3", "no kind was synthesized, tuned and certified (design.json says why)"),),
    },
    "replay": {
        "inputs": "`CONTROLLER_OR_TUNED.json` (a tuned, controller, tuned-gains or params file, "
        "or a gains block); on stdin CSV rows `t,dt,q,qd,q_ref,qd_ref,qdd_ref` (one per control "
        "period, no header; the measured position and velocity) (docs/deploy.md).",
        "outputs": "one commanded effort [N m] per row on stdout, flushed per line.",
    },
    "export-c": {
        "inputs": "`CONTROLLER_OR_TUNED.json`, as for `replay`.",
        "outputs": "in `--out`: `fricjax_controller.h`, `fricjax_controller.c` (the controller "
        "step in dependency-free C99) and `replay.c` (the `replay` loop in C) (docs/deploy.md).",
    },
}

_WIDTH = 100
#: Default output of ``python -m fricjax.app._docs`` (``--out``), relative to the working
#: directory (the repository root): never relative to this file, which is installed.
DOC_PATH = Path("docs") / "cli.md"


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def _help_of(parser: argparse.ArgumentParser, name: str) -> str:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for choice in action._choices_actions:
                if choice.dest == name:
                    return choice.help or ""
    return ""


def _cell(text: str) -> str:
    return " ".join(str(text).split()).replace("|", "\\|")


def _argument_rows(sub: argparse.ArgumentParser) -> list[str]:
    fmt = argparse.HelpFormatter(sub.prog, width=_WIDTH)
    rows = []
    for a in sub._actions:
        if isinstance(a, argparse._HelpAction):
            continue
        if a.option_strings:
            name = ", ".join(f"`{s}`" for s in a.option_strings)
        else:
            name = f"`{a.metavar or a.dest}`"
        if a.choices is not None:
            value = " \\| ".join(f"`{c}`" for c in a.choices)
        elif a.nargs == 0:
            value = "flag"
        else:
            value = f"`{a.metavar or a.dest.upper()}`" if a.option_strings else "positional"
        if a.nargs == "?":
            value += " (optional)"
        if a.required and a.option_strings:
            value += " (required)"
        default = "" if a.default in (None, False, argparse.SUPPRESS) else f"`{a.default}`"
        help_text = fmt._expand_help(a) if a.help else ""
        rows.append(f"| {name} | {value} | {default} | {_cell(help_text)} |")
    return rows


def _usage(sub: argparse.ArgumentParser) -> str:
    fmt = argparse.HelpFormatter(sub.prog, width=_WIDTH)
    fmt.add_usage(sub.usage, sub._actions, sub._mutually_exclusive_groups)
    return fmt.format_help().strip()


def _kinds_table() -> list[str]:
    """The controller kinds of :mod:`fricjax.controllers.registry` as a Markdown table: what
    each is, its gains fields with their units, what a tuner moves by default (on the kind's
    preset) and whether it has a sampled model (synthesis, certificates) and a C export."""

    rows = [
        "## Controller kinds",
        "",
        'Every `--kind` choice, a `"kind"` of a gains block (docs/formats.md): the registry '
        "`fricjax.controllers.registry` (units of a rotary joint; a prismatic axis has m, N). "
        "Tuned by default: on the kind's Table II preset for the built-in joint.",
        "",
        "| kind | controller | gains [unit] | tuned by default | sampled model | C export |",
        "| --- | --- | --- | --- | --- | --- |",
    ]

    for k in registry.kinds():
        fields = ", ".join(f"`{f}` [{k.units.get(f, '-')}]" for f in k.gains._fields)
        tuned = "-"
        if k.tuned and k.preset:
            tuned = ", ".join(
                f"`{f}` ({t})" for f, t in k.tuned(k.preset(nominal_of(paper_joint())))
            )
        yes = {True: "yes", False: "no"}
        rows.append(
            f"| `{k.name}` | {_cell(k.doc)} | {fields} | {tuned} "
            f"| {yes[k.lti is not None]} | {yes[k.c_step is not None]} |"
        )
    return rows


def cli_markdown(parser: argparse.ArgumentParser | None = None) -> str:
    """The text of docs/cli.md for ``parser`` (default :func:`fricjax.app.cli.build_parser`).

    Raises ``KeyError`` naming a subcommand that :data:`IO` does not describe.
    """

    parser = build_parser() if parser is None else parser
    subs = _subparsers(parser)
    missing = sorted(set(subs) - set(IO))
    if missing:
        raise KeyError(
            f"fricjax.app._docs.IO: no inputs/outputs for subcommands {missing}; add them"
        )
    lines = [
        "# Command-line reference",
        "",
        "<!-- Generated by `python -m fricjax.app._docs` from `fricjax.app.cli.build_parser()`;",
        "do not edit by hand (tests/test_docs.py checks that this file equals the generated",
        "text). -->",
        "",
        f"`fricjax COMMAND [options]`, or `python -m fricjax COMMAND`. {parser.description}",
        "`fricjax --version` prints the version. File formats: [formats.md](formats.md).",
        "",
        "Exit codes of every subcommand:",
        "",
        "| code | meaning |",
        "| --- | --- |",
        *[f"| {c} | {m} |" for c, m in EXIT_CODES],
        "",
        "Every failure ends in one line on stderr, `fricjax COMMAND: error: ...`, naming the "
        "field, the value and the fix; `--debug` (before or after COMMAND) adds the traceback. "
        "Flag values, input files and `--out` are checked before any computation. `--out` may "
        "name missing folders: they are created (like `mkdir -p`) when the result is written, "
        "provided the nearest existing one is a writable folder; an `--out` that is an existing "
        "folder where a file is expected (or a file where a folder is expected) is refused. "
        "Output files get the permissions of the user's umask.",
        "",
        "Subcommands: " + ", ".join(f"[`{n}`](#fricjax-{n})" for n in subs) + ".",
        "",
        *_kinds_table(),
    ]
    for name, sub in subs.items():
        io = IO[name]
        lines += ["", f"## fricjax {name}", "", _cell(_help_of(parser, name)) + "."]
        if sub.description:
            lines += ["", _cell(sub.description)]
        lines += ["", "```", _usage(sub), "```", ""]
        lines += ["| argument | value | default | meaning |", "| --- | --- | --- | --- |"]
        lines += _argument_rows(sub)
        lines += ["", f"**Inputs.** {io['inputs']}", "", f"**Outputs.** {io['outputs']}", ""]
        extra = io.get("exit", ())
        codes = ", ".join(f"{c} ({m})" for c, m in extra)
        lines.append("**Exit codes.** as above" + (f"; in particular {codes}." if codes else "."))
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Write docs/cli.md (``--check``: only compare; returns 1 if it differs)."""
    p = argparse.ArgumentParser(
        prog="python -m fricjax.app._docs", description=__doc__.split("\n")[0]
    )
    p.add_argument("--check", action="store_true", help="compare instead of writing")
    p.add_argument("--out", type=Path, default=DOC_PATH, help="the file (default docs/cli.md)")
    args = p.parse_args(argv)
    out = args.out
    text = cli_markdown()
    if args.check:
        same = out.exists() and out.read_text() == text
        print(f"{out}: {'up to date' if same else 'differs; run python -m fricjax.app._docs'}")
        return 0 if same else 1

    def write(tmp):
        Path(tmp).write_text(text)

    write_atomic(out, write)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
