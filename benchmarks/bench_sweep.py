"""Benchmark of the Monte Carlo sweep (issue 7): N samples of the paper trajectory, 3 controllers.

Target: 1000 samples x (PD, DOB, proposed) x 10.5 s at 1 kHz x 10 plant sub-steps (3.15e8
sub-steps) in < 15 s wall, compile included, on the 2-core machine. The sweep is timed cold
(its first call in this process, so compile included), with its compile time reported apart.

Beside it, in the same run: the best numba loop of the same closed loop
(``benchmarks/_numba_loops.py``: ``numba_batch`` with the batch loop inside the time loop and
``prange`` over one chunk per core, and ``numba_batch_outer``) on the first ``--numba-samples``
of the very same perturbed joints and noise sequences, after its JIT warm-up; its PD RMS is
checked against the sweep's. What each side runs per plant sub-step (printed): the sweep runs
every sample under PD, the DOB and the proposed controller (one controller per run, or all
three fused below ``FUSE_BELOW_RUNS`` runs); numba runs PD only (DOB and the proposed fuzzy
observer are not ported to numba), so its throughput is per PD sub-step. The plant (10 LuGre
sub-steps per control period) dominates both; the controller runs once per period. Ends with
one line of JSON.

Run: ``XLA_FLAGS=--xla_force_host_platform_device_count=2 python benchmarks/bench_sweep.py``
(the flag gives XLA one CPU device per core, over which the sweep shards its samples; without it
the script re-executes itself with it set, unless ``--no-reexec``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time


def main(argv=None) -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--samples", type=int, default=1000)
    p.add_argument("--numba-samples", type=int, default=64, help="batch of the numba loops")
    p.add_argument("--controller", help="CONTROLLER.json (tuned gains); default Table II")
    p.add_argument("--chunk", type=int, default=None)
    p.add_argument("--devices", type=int, default=os.cpu_count() or 1)
    p.add_argument("--no-reexec", action="store_true")
    p.add_argument("--layout", default="vmap", help="fricjax.simulate.LAYOUTS (run_sweep's)")
    args = p.parse_args(argv)
    flag = f"--xla_force_host_platform_device_count={args.devices}"
    if not args.no_reexec and flag not in os.environ.get("XLA_FLAGS", ""):
        env = dict(os.environ, XLA_FLAGS=(os.environ.get("XLA_FLAGS", "") + " " + flag).strip())
        os.execve(sys.executable, [sys.executable, *sys.argv, "--no-reexec"], env)

    import jax
    import numpy as np

    import fricjax  # noqa: F401  (float64)
    from fricjax import sweep as sw
    from fricjax.app.sweep_cli import controllers_from_json
    from fricjax.controllers import TABLE2_PD
    from fricjax.plant import paper_joint
    from fricjax.reference import paper_reference

    joint = paper_joint()
    if args.controller:
        with open(args.controller) as f:
            controllers = controllers_from_json(json.load(f), joint)
        source = args.controller
    else:
        from fricjax.controllers import dob, pd, proposed, table2_proposed
        from fricjax.controllers.presets import table2_dob

        controllers = {
            "pd": (pd(), TABLE2_PD),
            "dob": (dob(), table2_dob(joint)),
            "proposed": (proposed(), table2_proposed(joint)),
        }
        source = "Table II gains"

    ref = paper_reference()
    n, substeps = len(ref.t), 10
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    result = sw.run_sweep(
        controllers, args.samples, seed=0, chunk=args.chunk, progress=True, layout=args.layout
    )
    wall = time.perf_counter() - t0
    K = len(result.controllers)
    total = args.samples * K * n * substeps
    summary = sw.summarize(result)
    print(
        f"sweep: {args.samples} samples x {K} controllers x {n} periods x {substeps} "
        f"sub-steps = {total:.3g} sub-steps on {result.timing['n_devices']} device(s), "
        f"chunk {result.timing['chunk']}"
    )
    print(
        f"  wall {wall:.2f} s cold (compile {result.timing['compile_s']:.2f} s, run "
        f"{result.timing['run_s']:.2f} s) -> {total / wall:.3g} sub-steps/s overall, "
        f"{result.timing['substeps_per_s']:.3g} after compile"
    )
    for name, c in summary["controllers"].items():
        print(
            f"  {name:>9}: RMS median {c['rms_median']:.4g}, p95 {c['rms_p95']:.4g} rad, "
            f"diverged {c['diverged_fraction']:.1%}"
        )
    print(f"  P(proposed beats DOB) = {summary['p_proposed_beats_dob']} ({source})")

    # ---- numba: the same PD closed loop on the first samples' joints and noise
    import _numba_loops as nl

    B = min(args.numba_samples, args.samples)
    vspec = sw.validate_spec(sw.default_spec(), joint)
    values, keys = sw._draw_all(vspec, 0, 0, B)
    joints = [sw.perturb(joint, dict(zip(vspec.names, row))) for row in values]
    joints = [jax.tree_util.tree_map(float, j) for j in joints]
    table = nl.joint_table(joints)
    noise = np.stack(
        [j.torque_noise * np.asarray(jax.random.normal(k, (n,))) for j, k in zip(joints, keys)]
    )
    rq, rqd, rqdd = (np.asarray(x, float) for x in (ref.q, ref.qd, ref.qdd))
    nb = {}
    ncores = os.cpu_count() or 1
    for name, call in (
        (
            "numba_batch",
            lambda P, nz: nl.numba_batch(
                P, rq, rqd, rqdd, nz, TABLE2_PD.kp, TABLE2_PD.kd, 1e-3, substeps, ncores
            ),
        ),
        (
            "numba_batch_outer",
            lambda P, nz: nl.numba_batch_outer(
                P, rq, rqd, rqdd, nz, TABLE2_PD.kp, TABLE2_PD.kd, 1e-3, substeps
            ),
        ),
    ):
        call(table[:2], noise[:2])  # JIT warm-up
        times = []
        for _ in range(3):
            t = time.perf_counter()
            q = call(table, noise)
            times.append(time.perf_counter() - t)
        med = float(np.median(times))
        nb[name] = B * n * substeps / med
        mask = np.asarray(ref.t) >= 0.5 - 1e-9
        rms_nb = np.sqrt(np.mean((q[:, mask] - rq[mask]) ** 2, axis=1))
        dev = float(np.max(np.abs(rms_nb / result.metrics.rms[:B, 0] - 1)))
        print(
            f"{name}: {B} PD runs, median {med:.2f} s -> {nb[name]:.3g} sub-steps/s; "
            f"PD RMS vs sweep: max rel. diff {dev:.2e}"
        )
    print(
        f"per plant sub-step: the sweep ran {K} controllers ({', '.join(result.controllers)}) x "
        f"{args.samples} samples ({'fused' if result.timing.get('fused') else 'one per run'}); "
        f"numba ran PD on the first {B} of the same samples (same joints, same noise)"
    )
    best = max(nb, key=nb.get)
    ratio = result.timing["substeps_per_s"] / nb[best]
    print(
        f"sweep / best numba ({best}) throughput after compile: {ratio:.2f}x; "
        f"overall (compile included): {total / wall / nb[best]:.2f}x"
    )
    print(
        json.dumps(
            {
                "benchmark": "sweep",
                "samples": args.samples,
                "controllers": K,
                "substeps_total": total,
                "wall_s": round(wall, 3),
                "compile_s": round(result.timing["compile_s"], 3),
                "run_s": round(result.timing["run_s"], 3),
                "n_devices": result.timing["n_devices"],
                "sweep_substeps_per_s": result.timing["substeps_per_s"],
                "sweep_substeps_per_s_with_compile": total / wall,
                "numba_best": best,
                "numba_substeps_per_s": nb[best],
                "numba_all": nb,
                "ratio_vs_numba": ratio,
                "p_proposed_beats_dob": summary["p_proposed_beats_dob"],
                "gains": source,
                "numba_ran": f"PD on the first {B} samples",
                "sweep_ran": f"{K} controllers x {args.samples} samples",
                "target_wall_s": 15.0,
                "layout": args.layout,
                "load_start": load0,
                "load_end": os.getloadavg()[0],
            }
        )
    )
    return 0


if __name__ == "__main__":
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    sys.exit(main())
