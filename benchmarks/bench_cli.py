"""Benchmark: wall time of CLI commands cold (an empty compilation cache) and warm (the cache the
cold run filled), side by side, each run a fresh process as a user starts it.

Default mode: ``fricjax identify`` on the EMPS estimation log (tests/data/emps, 24 841 rows) and
``fricjax synthesize`` on the built-in joint. For each, ``--repeats`` pairs are run; each pair
starts from a new empty cache folder (``FRICJAX_CACHE``), so every cold run compiles everything
and the warm run right after it reads the same cache. Reports the medians and the warm/cold ratio
(issue 28's target: at most 0.5), and ends with one line of JSON.

``--identify``: issue 28's "identify in seconds" figure. ``fricjax identify`` on the EMPS log
(``--position-unit m --effort-unit N``), one cold run into a new cache folder (the compilation,
reported apart), then ``--repeats`` warm runs (fresh processes reading that cache), median
of the wall time and of the process's CPU time (user + system);
and, in one process, :func:`fricjax.identify.identify` called twice on the loaded log (the
first call compiles or reads the cache, the second is the pipeline's own time with nothing
left to compile). ``--baseline DIR``: the same on another source tree (e.g. ``git archive``
of an earlier commit, with ``fricjax/identify`` and ``fricjax/tune`` linked to its
``identify``/``tune``), each warm run of the two interleaved, so both see the same load. The
1-minute load average is printed with every timing (the machine is shared).

``--log PATH [--units rad,Nm]``: another log than EMPS (e.g. the built-in joint's
``identification_experiment()`` written as CSV).

Run: ``python benchmarks/bench_cli.py [--repeats 3]`` or
``python benchmarks/bench_cli.py --identify [--repeats 5] [--baseline DIR] [--log PATH]``.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EMPS = ROOT / "tests" / "data" / "emps" / "emps_estimation.csv"

IN_PROCESS = """
import json, sys, time
t0 = time.perf_counter()
from fricjax.identify import identify, load_log
t_import = time.perf_counter() - t0
log = load_log(sys.argv[1], position_unit=sys.argv[2], effort_unit=sys.argv[3])
out = {"import_s": t_import}
for k in ("first_s", "second_s"):
    t0 = time.perf_counter()
    res = identify(log)
    out[k] = time.perf_counter() - t0
out["inertia"] = res.params["inertia"]
print(json.dumps(out))
"""


def commands(out: Path) -> dict[str, list[str]]:
    cli = [sys.executable, "-m", "fricjax.app.cli"]
    return {
        "identify_emps": [*cli, "identify", str(EMPS), "--out", str(out / "params.json")],
        "synthesize_builtin": [*cli, "synthesize", "--out", str(out / "controller.json")],
    }


def timed(cmd: list[str], env: dict, cwd=None) -> float:
    return timed_cpu(cmd, env, cwd)[0]


def timed_cpu(cmd: list[str], env: dict, cwd=None) -> tuple[float, float]:
    """``(wall, cpu)`` seconds of a fresh process (cpu: its user + system time, less
    sensitive to the other jobs on the machine than the wall time)."""
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=cwd)
    dt = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        raise SystemExit(f"{cmd[3:5]} failed (exit {done.returncode}): {done.stderr.strip()}")
    return dt, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)


def load1() -> float:
    return os.getloadavg()[0]


def _tree_env(tree: Path | None, cache: Path) -> dict:
    env = {**os.environ, "FRICJAX_CACHE": str(cache)}
    if tree is not None:  # the other tree's packages first on the path (before the editable one)
        env["PYTHONPATH"] = str(tree)
    return env


def identify_warm(args) -> dict:
    trees = {"this": None}
    if args.baseline:
        trees = {"baseline": Path(args.baseline).resolve(), "this": None}
    log_path = Path(args.log).resolve() if args.log else EMPS
    pu, eu = args.units.split(",") if args.log else ("m", "N")
    res: dict[str, float] = {"rows": sum(1 for _ in open(log_path)) - 1}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)

        def cli(name):
            return [
                sys.executable,
                "-m",
                "fricjax.app.cli",
                "identify",
                str(log_path),
                "--position-unit",
                pu,
                "--effort-unit",
                eu,
                "--no-progress",
                "--out",
                str(tmp / f"{name}.json"),
            ]

        envs = {n: _tree_env(t, tmp / f"cache_{n}") for n, t in trees.items()}
        for n in trees:
            cold = timed(cli(n), envs[n], tmp)
            print(f"{n:9s} cold (compiles, fills the cache) {cold:6.2f} s  load {load1():.2f}")
            res[f"{n}_cold_s"] = cold
        warm: dict[str, list[float]] = {n: [] for n in trees}
        cpu: dict[str, list[float]] = {n: [] for n in trees}
        for r in range(args.repeats):
            for n in trees:
                t, c = timed_cpu(cli(n), envs[n], tmp)
                warm[n].append(t)
                cpu[n].append(c)
                line = f"{n:9s} warm {r}: {t:6.2f} s (cpu {c:5.2f} s)  load {load1():.2f}"
                print(line, flush=True)
        for n in trees:
            res[f"{n}_warm_s"] = statistics.median(warm[n])
            res[f"{n}_warm_cpu_s"] = statistics.median(cpu[n])
            done = subprocess.run(
                [sys.executable, "-c", IN_PROCESS, str(log_path), pu, eu],
                env=envs[n],
                cwd=tmp,
                capture_output=True,
                text=True,
            )
            if done.returncode != 0:
                raise SystemExit(f"in-process identify failed: {done.stderr.strip()[-2000:]}")
            ip = json.loads(done.stdout.strip().splitlines()[-1])
            print(
                f"{n:9s} in one process: import {ip['import_s']:.2f} s, identify first "
                f"{ip['first_s']:.2f} s, second {ip['second_s']:.2f} s  load {load1():.2f}"
            )
            for k in ("import_s", "first_s", "second_s"):
                res[f"{n}_inprocess_{k}"] = ip[k]
            params = json.loads((tmp / f"{n}.json").read_text())
            res[f"{n}_inertia"] = params["inertia"]
    if "baseline_warm_s" in res:
        res["warm_speedup"] = res["baseline_warm_s"] / res["this_warm_s"]
        res["warm_cpu_speedup"] = res["baseline_warm_cpu_s"] / res["this_warm_cpu_s"]
    res["target_warm_s"] = 5.0
    res["load_avg_1min"] = load1()
    return res


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--identify", action="store_true", help="identify's warm time (issue 28)")
    ap.add_argument("--baseline", metavar="DIR", help="with --identify: a tree to compare with")
    ap.add_argument("--log", help="with --identify: another log (CSV) instead of EMPS")
    ap.add_argument("--units", default="rad,Nm", help="with --log: position,effort units")
    args = ap.parse_args(argv)
    if args.identify:
        res = identify_warm(args)
        print(json.dumps({k: round(v, 4) for k, v in res.items()}))
        return
    res: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        times: dict[str, dict[str, list[float]]] = {}
        for r in range(args.repeats):
            env = {**os.environ, "FRICJAX_CACHE": str(tmp / f"cache{r}")}
            for name, cmd in commands(tmp).items():
                cold, warm = timed(cmd, env), timed(cmd, env)
                t = times.setdefault(name, {"cold": [], "warm": []})
                t["cold"].append(cold)
                t["warm"].append(warm)
                print(f"{name:20s} repeat {r}: cold {cold:6.1f} s, warm {warm:6.1f} s", flush=True)
        for name, t in times.items():
            cold, warm = statistics.median(t["cold"]), statistics.median(t["warm"])
            res[f"{name}_cold_s"] = cold
            res[f"{name}_warm_s"] = warm
            res[f"{name}_warm_over_cold"] = warm / cold
    res["load_avg_1min"] = load1()
    print(json.dumps({k: round(v, 3) for k, v in res.items()}))


if __name__ == "__main__":
    main()
