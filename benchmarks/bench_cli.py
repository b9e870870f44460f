"""Benchmark: wall time of CLI commands cold (an empty compilation cache) and warm (the cache the
cold run filled), side by side, each run a fresh process as a user starts it.

Commands: ``fricjax identify`` on the EMPS estimation log (tests/data/emps, 24 841 rows) and
``fricjax synthesize`` on the built-in joint. For each, ``--repeats`` pairs are run; each pair
starts from a new empty cache folder (``FRICJAX_CACHE``), so every cold run compiles everything
and the warm run right after it reads the same cache. Reports the medians and the warm/cold ratio
(issue 28's target: at most 0.5), and ends with one line of JSON.

Run: ``python benchmarks/bench_cli.py [--repeats 3]``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EMPS = ROOT / "tests" / "data" / "emps" / "emps_estimation.csv"


def commands(out: Path) -> dict[str, list[str]]:
    cli = [sys.executable, "-m", "fricjax.app.cli"]
    return {
        "identify_emps": [*cli, "identify", str(EMPS), "--out", str(out / "params.json")],
        "synthesize_builtin": [*cli, "synthesize", "--out", str(out / "controller.json")],
    }


def timed(cmd: list[str], env: dict) -> float:
    t0 = time.perf_counter()
    done = subprocess.run(cmd, env=env, capture_output=True, text=True)
    dt = time.perf_counter() - t0
    if done.returncode != 0:
        raise SystemExit(f"{cmd[3]} failed (exit {done.returncode}): {done.stderr.strip()}")
    return dt


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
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
    res["load_avg_1min"] = os.getloadavg()[0]
    print(json.dumps({k: round(v, 3) for k, v in res.items()}))


if __name__ == "__main__":
    main()
