"""The benchmarks ``fricjax reproduce --bench`` runs (its stage ``bench``): which, with what
arguments (:data:`BENCHES`), how each is run (a fresh process of a source checkout's
``benchmarks/``: :func:`run_bench`) and which named figures its closing JSON line gives
(:func:`bench_json`, :func:`bench_figures`). Speed figures are the machine's as much as the
code's: each documented one's tolerance is its spread over runs on the shared development
machine (``fricjax/data/figures.json``), and only figures that stayed within a quarter of
themselves have a name; docs/performance.md gives the others' measured ranges."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

from fricjax.errors import NoAnswerError

#: The benchmarks the docs quote, run by stage ``bench`` (``--bench``), each a fresh process of
#: a source checkout's ``benchmarks/`` whose last line of output is one JSON object:
#: ``(key, script, arguments, extra environment)``: bench_sweep as docs/performance.md quotes it
#: (1000 samples x 3 controllers, cold: no persistent cache), bench_lmi whole, bench_cli's
#: identify on EMPS with 3 warm runs, bench_tune's nominal problem at seed 0 only (30 s of each
#: method's clock, CMA-ES at sigma0 0.3 alone, the race's; docs/tune.md's table is 3 seeds and
#: the robust problem too, about 25 minutes), bench_common_p whole (docs/lmi.md's table of
#: the largest box with a common P; 1 to 3 minutes, 6 at load ~9). Not bench_simulate: none
#: of its figures came back within a quarter of itself over six runs on the shared 2-core
#: machine (docs/performance.md gives their range), so no tolerance would be both honest and
#: useful.
BENCHES = (
    ("sweep", "bench_sweep.py", ("--samples", "1000"), {"FRICJAX_CACHE": "0"}),
    ("lmi", "bench_lmi.py", (), {}),
    ("identify", "bench_cli.py", ("--identify", "--repeats", "3"), {}),
    ("tune", "bench_tune.py", ("--only", "nominal", "--seeds", "0", "--cma-sigma", "0.3"), {}),
    ("common_p", "bench_common_p.py", (), {}),
)

#: bench_common_p's rows (its controllers) and the names of their figures.
COMMON_P_ROWS = {
    "proposed (synthesized)": "proposed_synthesized",
    "proposed (fricjax tune)": "proposed_gradient",
    "pd (tuned v2, robust)": "pd_v2",
    "dob (tuned v2, robust)": "dob_v2",
    "proposed (tuned v2, robust)": "proposed_v2",
    "fuzzy_ff (tuned v2, robust)": "fuzzy_ff_v2",
}


def bench_json(stdout: str) -> dict:
    """The JSON object a benchmark ends with: its last output line that starts with ``{``
    (ValueError when there is none: the benchmark did not finish)."""
    for line in reversed(stdout.strip().splitlines()):
        if line.startswith("{"):
            return json.loads(line)
    raise ValueError("no JSON line in the benchmark's output")


def bench_figures(key: str, r: dict) -> dict:
    """Named figures of benchmark ``key``'s JSON line ``r`` (:data:`BENCHES`): those that came
    back within a quarter of themselves over six runs on the shared machine: the share of the
    sweep's cold wall time spent running after compile and a cold LMI synthesis over a re-solve
    (ratios of two timings of one process, which move less with the load than either timing);
    the candidates of 16 the LMI barrier backend decided alone (a count); identify's warm CPU
    time [s] (user + system, less moved by the load than its wall time); the final certified
    cost [rad] of the trust region, Nelder-Mead and CMA-ES on bench_tune's nominal problem
    (each stops improving before its 30 s ends, so the load moves them little). Not the race
    ``best`` (which search it backs turns on the timing of its early steps: 1.691e-4, 1.691e-4
    and 1.732e-4 rad in three runs of the race of three, 1.60e-4 to 2.27e-4 before; docs/tune.md)
    nor the sweep's throughput over numba's (1.60 to 2.59);
    per controller of bench_common_p (:data:`COMMON_P_ROWS`) its largest frozen-vertex spectral
    radius, the largest fraction of the +-20 % box with a common P (a multiple of its bisection
    step 1/32; NaN where not even the nodes' nominal models share one: outside any
    tolerance), that box's half-width in
    percent of every parameter (20 x the fraction) and the nodes the common P drops (a count).
    Every other figure of a benchmark stays in its output (``DIR/bench/KEY.txt``)."""
    if key == "sweep":
        return {"bench.sweep.run_share": r["run_s"] / r["wall_s"]}
    if key == "lmi":
        return {
            "bench.lmi.cold_over_resolve": r["cold_ms"] / r["resolve_ms"],
            "bench.lmi.barrier_decided": float(r["barrier_decided"]),
        }
    if key == "identify":
        return {"bench.identify.warm_cpu_s": r["this_warm_cpu_s"]}
    if key == "tune":  # the final certified cost [rad] of each method, nominal, seed 0
        run = r["nominal"]["runs"][0]
        return {f"bench.tune.nominal.{m}_final": run[f"{m}_final"]
                for m in ("grad", "nm", "cma")}  # fmt: skip
    if key == "common_p":
        out = {}
        for row, name in COMMON_P_ROWS.items():
            c = r["rows"][row]
            frac = c["box_fraction"]
            frac = math.nan if frac is None else frac  # None: no node set shares a common P
            out[f"bench.common_p.{name}.largest_radius"] = c["largest_radius"]
            out[f"bench.common_p.{name}.box_fraction"] = frac
            out[f"bench.common_p.{name}.box_percent"] = 20.0 * frac
            out[f"bench.common_p.{name}.dropped_nodes"] = float(len(c["dropped_for_common"]))
        return out
    raise KeyError(key)


def benchmarks_dir() -> Path | None:
    """``benchmarks/`` of the source checkout fricjax is imported from (None: an installed
    package, which ships no benchmarks)."""
    d = Path(__file__).resolve().parents[2] / "benchmarks"
    return d if (d / "bench_sweep.py").is_file() else None


def run_bench(folder: Path, key: str, script: str, argv, env: dict, out: Path) -> dict:
    """Run one benchmark as a fresh process (its output kept in ``out/bench/KEY.txt``) and
    return :func:`bench_figures` of its JSON line; a failed run raises
    :class:`fricjax.errors.NoAnswerError` (the command exits 3) with the end of its stderr."""
    done = subprocess.run(
        [sys.executable, str(folder / script), *argv],
        env={**os.environ, **env}, capture_output=True, text=True, cwd=folder.parent,
    )  # fmt: skip
    log = out / "bench" / f"{key}.txt"
    log.parent.mkdir(parents=True, exist_ok=True)
    log.write_text(done.stdout + "\n--- stderr\n" + done.stderr)
    if done.returncode != 0:  # the stages before it are in figures.json already
        raise NoAnswerError(
            f"benchmarks/{script} failed (exit {done.returncode}): {done.stderr.strip()[-300:]}; "
            f"its output: {log}; run it alone to see why"
        )
    return bench_figures(key, bench_json(done.stdout))
