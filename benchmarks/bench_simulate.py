"""Benchmark of the closed-loop simulator (issue 2, item 6).

Plant sub-steps per second of ``fricjax.simulate`` on the built-in joint (two-mass, LuGre,
delay, noise, encoder, velocity filter) under PD with Table II gains on the paper's trajectory
(10 s + 0.5 s warm-up, 1 kHz control, 10 sub-steps: 105 010 sub-steps a run), side by side with
the same closed loop as a plain NumPy loop and as numba ``@njit`` loops (benchmarks/
_numba_loops.py), for one trajectory and for batches of 256 and 1024 perturbed plants; and the
time of a gradient over that of the forward pass, in forward and reverse mode.

Every timing is after a warm-up call (compile time reported apart), ``block_until_ready``, the
median of ``--repeats`` runs. The NumPy loop is timed on a shorter horizon and extrapolated
(said so in the output). The numba loops reproduce fricjax's trajectories from the same
pre-generated noise; the largest ``|q|`` difference is printed. Ends with one JSON line.

    python benchmarks/bench_simulate.py [--repeats 5] [--quick]
"""

from __future__ import annotations

import os

# Two host devices (one per core of the 2-core machine, against numba's 2 threads) so that
# fricjax.batch.simulate_batch shards a batch over both cores; set before jax starts. `import
# fricjax` adds its other XLA option (one kernel per closed-loop scan, fricjax/_xla.py) and keeps
# this count.
os.environ["XLA_FLAGS"] = (
    os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2"
).strip()

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import fricjax  # noqa: E402, F401  (float64)
from fricjax._xla import VECTOR_WIDTH_KEY  # noqa: E402
from fricjax.batch import simulate_batch  # noqa: E402
from fricjax.controllers import TABLE2_PD, PDGains, pd  # noqa: E402
from fricjax.plant import paper_joint  # noqa: E402
from fricjax.reference import paper_reference  # noqa: E402
from fricjax.simulate import rms_error, simulate  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _numba_loops as loops  # noqa: E402

DT, SUBSTEPS = 1e-3, 10


def timed(fn, repeats):
    """(first-call seconds, median seconds of ``repeats`` further calls, last result)."""
    t = time.perf_counter()
    out = jax.block_until_ready(fn())
    first = time.perf_counter() - t
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        out = jax.block_until_ready(fn())
        ts.append(time.perf_counter() - t)
    return first, float(np.median(ts)), out


def perturbed_joints(base, B, seed=0):
    """``B`` joints with inertias, friction levels, bristle and gear stiffness scaled by
    independent factors in [0.8, 1.2] (sample 0 is the nominal joint)."""
    rng = np.random.default_rng(seed)
    out = [base]
    for _ in range(B - 1):
        f = rng.uniform(0.8, 1.2, 8)
        fr, st, tr = base.friction, base.friction.stribeck, base.transmission
        out.append(
            base._replace(
                inertia=base.inertia * f[0],
                friction=fr._replace(
                    stribeck=st._replace(
                        fc_pos=st.fc_pos * f[1],
                        fc_neg=st.fc_neg * f[2],
                        fs_pos=st.fs_pos * f[3],
                        fs_neg=st.fs_neg * f[4],
                    ),
                    sigma0=fr.sigma0 * f[5],
                ),
                transmission=tr._replace(
                    link_inertia=tr.link_inertia * f[6], stiffness=tr.stiffness * f[7]
                ),
            )
        )
    return out


def stack(joints):
    return jax.tree_util.tree_map(lambda *xs: jnp.asarray(np.array(xs, dtype=float)), *joints)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5, help="timed repeats (median)")
    ap.add_argument("--quick", action="store_true", help="batch of 256 only, fewer repeats")
    args = ap.parse_args(argv)
    R = args.repeats
    joint, ref = paper_joint(), paper_reference(DT)
    n = len(ref.t)
    steps = n * SUBSTEPS
    kp, kd = TABLE2_PD.kp, TABLE2_PD.kd
    rq, rqd, rqdd = (np.asarray(x, dtype=float) for x in (ref.q, ref.qd, ref.qdd))
    print(
        f"fricjax closed-loop benchmark: {n} periods x {SUBSTEPS} sub-steps = {steps} "
        f"sub-steps per run; jax {jax.__version__}, devices {jax.devices()}, "
        f"{os.cpu_count()} CPUs"
    )
    res = {"benchmark": "simulate", "load_start": os.getloadavg()[0]}

    # ---- one trajectory ------------------------------------------------------------------
    key = jax.random.PRNGKey(0)
    noise = np.asarray(joint.torque_noise * jax.random.normal(key, (n,)))
    c_s, t_s, traj = timed(lambda: simulate(joint, pd(), TABLE2_PD, ref, key=key), R)
    q_fx = np.asarray(traj.q)
    P = loops.joint_table([joint])
    t0 = time.perf_counter()
    loops.numba_single(P[0], rq, rqd, rqdd, noise, kp, kd, DT, SUBSTEPS)
    c_nb = time.perf_counter() - t0
    _, t_nb, q_nb = timed(
        lambda: loops.numba_single(P[0], rq, rqd, rqdd, noise, kp, kd, DT, SUBSTEPS), max(R, 10)
    )
    n_np = 300
    _, t_np, q_np = timed(
        lambda: loops.numpy_loop(P, rq, rqd, rqdd, noise[None], kp, kd, DT, SUBSTEPS, n_np), 1
    )
    t_np *= n / n_np
    print(f"\nsingle trajectory (RMS {float(rms_error(traj)):.5f} rad):")
    print(
        f"  fricjax simulate : {t_s * 1e3:9.1f} ms  {steps / t_s:10.3g} sub-steps/s  "
        f"(first call incl. compile {c_s:.2f} s)"
    )
    print(
        f"  numba @njit      : {t_nb * 1e3:9.1f} ms  {steps / t_nb:10.3g} sub-steps/s  "
        f"(compile {c_nb:.2f} s)  max|q - fricjax| = {np.abs(q_nb - q_fx).max():.2e} rad"
    )
    print(
        f"  NumPy loop       : {t_np * 1e3:9.1f} ms  {steps / t_np:10.3g} sub-steps/s  "
        f"(timed on {n_np} periods, extrapolated)  max|q - fricjax| = "
        f"{np.abs(q_np[0] - q_fx[:n_np]).max():.2e} rad"
    )
    print(f"  ratio fricjax / numba = {t_nb / t_s:.3f}   fricjax / NumPy = {t_np / t_s:.1f}")
    res.update(
        substeps_per_s_single=steps / t_s, ratio_vs_numba_single=t_nb / t_s, compile_s=c_s - t_s
    )

    # ---- batches of perturbed plants -------------------------------------------------------
    vm = jax.jit(jax.vmap(lambda j, k: simulate(j, pd(), TABLE2_PD, ref, key=k).q))
    for B in [256] if args.quick else [256, 1024]:
        Rb = 1 if (args.quick or B > 256) else max(1, min(R, 3))  # 1024: ~1-2 min a run
        joints = perturbed_joints(joint, B)
        J = stack(joints)
        keys = jax.random.split(jax.random.PRNGKey(1), B)
        noise_b = np.asarray(
            jax.vmap(lambda jj, k: jj.torque_noise * jax.random.normal(k, (n,)))(J, keys)
        )
        Pb = loops.joint_table(joints)
        c_v, t_v, q_v = timed(lambda J=J, keys=keys: vm(J, keys), Rb)
        # the same vmap compiled with 512-bit vectors (fricjax._xla.batch_compiler_options)
        t0 = time.perf_counter()
        vm512 = vm.lower(J, keys).compile({VECTOR_WIDTH_KEY: 512})
        c_v5 = time.perf_counter() - t0
        _, t_v5, q_v5 = timed(lambda J=J, keys=keys, f=vm512: f(J, keys), Rb)
        c_sv, t_sv, tr_sv = timed(
            lambda J=J, keys=keys: (
                simulate_batch(J, pd(), TABLE2_PD, ref, keys=keys, layout="vmap").q
            ),
            Rb,
        )
        c_sh, t_sh, tr_sh = timed(
            lambda J=J, keys=keys: simulate_batch(J, pd(), TABLE2_PD, ref, keys=keys).q, Rb
        )
        q_v, q_sh = np.asarray(q_v), np.asarray(tr_sh)
        same = bool(
            np.array_equal(q_sh, np.asarray(tr_sv)) and np.array_equal(np.asarray(q_v5), q_v)
        )
        if B == 256 or args.quick:  # numba compile (first call) on a tiny batch
            loops.numba_batch(Pb[:2], rq, rqd, rqdd, noise_b[:2], kp, kd, DT, SUBSTEPS, 2)
            loops.numba_batch_outer(Pb[:2], rq, rqd, rqdd, noise_b[:2], kp, kd, DT, SUBSTEPS)
        _, t_nbb, q_nbb = timed(
            lambda Pb=Pb, noise_b=noise_b: loops.numba_batch(
                Pb, rq, rqd, rqdd, noise_b, kp, kd, DT, SUBSTEPS, 2
            ),
            Rb,
        )
        _, t_nbo, _ = timed(
            lambda Pb=Pb, noise_b=noise_b: loops.numba_batch_outer(
                Pb, rq, rqd, rqdd, noise_b, kp, kd, DT, SUBSTEPS
            ),
            Rb,
        )
        n_npb = 50
        _, t_npb, q_npb = timed(
            lambda Pb=Pb, noise_b=noise_b, m=n_npb: loops.numpy_loop(
                Pb, rq, rqd, rqdd, noise_b, kp, kd, DT, SUBSTEPS, m
            ),
            1,
        )
        t_npb *= n / n_npb
        best_nb = min(t_nbb, t_nbo)
        best_fx = min(t_v, t_v5, t_sv, t_sh)
        tot = B * steps
        print(f"\nbatch of {B} perturbed plants ({tot:.3g} sub-steps):")
        print(
            f"  fricjax vmap, 1 device     : {t_v:8.3f} s  {tot / t_v:10.3g} sub-steps/s  "
            f"(first call {c_v:.1f} s)"
        )
        print(
            f"  fricjax vmap, 1 device, 512-bit vectors: {t_v5:8.3f} s  {tot / t_v5:10.3g} "
            f"sub-steps/s  (compile {c_v5:.1f} s)"
        )
        nd = len(jax.devices())
        print(
            f"  fricjax simulate_batch, {nd} dev, layout vmap: {t_sv:8.3f} s  "
            f"{tot / t_sv:10.3g} sub-steps/s  (first call {c_sv:.1f} s)"
        )
        print(
            f"  fricjax simulate_batch, {nd} dev, layout trailing (default): {t_sh:8.3f} s  "
            f"{tot / t_sh:10.3g} sub-steps/s  (first call {c_sh:.1f} s)  "
            f"max|q - vmap| = {np.abs(q_sh - q_v).max():.2e}; layouts and vector widths "
            f"bit-identical: {same}"
        )
        print(
            f"  trailing / vmap layout time = {t_sh / t_sv:.3f}; 512 / 256-bit (1 device) = "
            f"{t_v5 / t_v:.3f}; simulate_batch trailing over 1-device vmap = {t_sh / t_v:.3f}"
        )
        print(
            f"  numba time-outer, batch-inner, prange 2 chunks: {t_nbb:8.3f} s  "
            f"{tot / t_nbb:10.3g} sub-steps/s  max|q - fricjax| = "
            f"{np.abs(q_nbb - q_v).max():.2e} rad"
        )
        print(
            f"  numba prange over batch, time inner : {t_nbo:8.3f} s  {tot / t_nbo:10.3g} "
            f"sub-steps/s"
        )
        print(
            f"  NumPy loop over time, arrays over batch: {t_npb:8.3f} s  {tot / t_npb:10.3g} "
            f"sub-steps/s (timed on {n_npb} periods, extrapolated)  max|q - fricjax| = "
            f"{np.abs(q_npb - q_v[:, :n_npb]).max():.2e}"
        )
        print(
            f"  ratio best fricjax / best numba = {best_nb / best_fx:.2f}   "
            f"fricjax / NumPy = {t_npb / best_fx:.1f}"
        )
        res[f"substeps_per_s_{B}"] = tot / best_fx
        res[f"ratio_vs_numba_{B}"] = best_nb / best_fx
        res[f"substeps_per_s_{B}_vmap_1dev"] = tot / t_v
        res[f"substeps_per_s_{B}_numba"] = tot / best_nb
        res[f"trailing_over_vmap_layout_{B}"] = t_sh / t_sv
        res[f"width512_over_256_{B}"] = t_v5 / t_v
        res[f"ratio_vs_numba_{B}_vmap_layout"] = best_nb / t_sv
        res[f"ratio_vs_numba_{B}_1dev_vmap_256"] = best_nb / t_v

    # ---- gradient over forward --------------------------------------------------------------
    # 6 parameters: the PD gains (kp, kd, feed-forward inertia) and, as a tuner of a robust
    # controller would also want, the joint's inertia, Coulomb level and bristle stiffness.
    theta0 = jnp.array(
        [kp, kd, 0.0, joint.inertia, joint.friction.stribeck.fc_pos, joint.friction.sigma0]
    )

    def loss(th):
        st = joint.friction.stribeck._replace(fc_pos=th[4])
        jt = joint._replace(
            inertia=th[3], friction=joint.friction._replace(stribeck=st, sigma0=th[5])
        )
        return rms_error(simulate(jt, pd(), PDGains(th[0], th[1], th[2]), ref, key=key))

    f_fwd = jax.jit(loss)
    f_jf = jax.jit(jax.jacfwd(loss))
    f_rev = jax.jit(jax.grad(loss))
    Rg = max(1, min(R, 3))
    c_f, t_f, v = timed(lambda: f_fwd(theta0), R)
    c_jf, t_jf, g_jf = timed(lambda: f_jf(theta0), Rg)
    c_rv, t_rv, g_rv = timed(lambda: f_rev(theta0), Rg)
    rel = float(jnp.max(jnp.abs(g_jf - g_rv) / (jnp.abs(g_rv) + 1e-30)))
    print(f"\ngradient of RMS w.r.t. {theta0.size} parameters (kp, kd, J_n, J, Fc+, sigma0):")
    print(f"  forward pass          : {t_f * 1e3:8.1f} ms (compile {c_f - t_f:.1f} s)")
    print(
        f"  jacfwd (6 tangents)   : {t_jf * 1e3:8.1f} ms = {t_jf / t_f:5.2f} x forward "
        f"(compile {c_jf - t_jf:.1f} s)"
    )
    print(
        f"  grad (reverse)        : {t_rv * 1e3:8.1f} ms = {t_rv / t_f:5.2f} x forward "
        f"(compile {c_rv - t_rv:.1f} s)   max rel diff fwd/rev {rel:.1e}"
    )
    print(f"  gradient {np.asarray(g_jf)}")
    res.update(grad_over_forward_fwd=t_jf / t_f, grad_over_forward_rev=t_rv / t_f)
    res["load_end"] = os.getloadavg()[0]  # 1-minute load average (the machine is shared)
    print(
        json.dumps(
            {
                k: (
                    round(v, 4)
                    if isinstance(v, float) and abs(v) < 1e3
                    else (float(f"{v:.4g}") if isinstance(v, float) else v)
                )
                for k, v in res.items()
            }
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
