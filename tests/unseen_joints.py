"""Unseen rigid rotary joints for the design chain (test-only code, not part of the package).

:func:`rotary_log`: a rigid rotary joint with LuGre friction of asymmetric levels, integrated by
scipy's ``solve_ivp(method="Radau")`` (not fricjax's plant), servoed by a PD (on the true
state, sampled at 1 kHz) that holds it, the amplifier noise a torque constant over each 1 kHz
period; the log holds what a drive logs: ``t``, the encoder position ``q`` (``counts`` per
revolution), the commanded torque ``tau`` and the reference ``q_ref`` played. Friction and bias
scale with the inertia (the same accelerations as :data:`oracles.LUGRE` on its 0.05 kg m^2
joint), so a light and a heavy joint differ in their scale and encoder, not in how
friction-dominated they are. The excitation is :func:`oracles.issue_reference` (shortened
with ``paper_duration``).
"""

from __future__ import annotations

import numpy as np
import oracles  # tests/oracles.py (pytest puts tests/ on sys.path)

#: The two joints of issue 24: a light one with a coarse encoder, a heavy one with a fine one.
LIGHT = {"inertia": 0.005, "counts": 2**14}
HEAVY = {"inertia": 0.5, "counts": 2**17}


def rotary_params(inertia: float) -> dict:
    """LuGre parameters of :data:`oracles.LUGRE` scaled by ``inertia / 0.05`` (levels, viscous,
    ``sigma0``, ``sigma1``): the same presliding range and accelerations."""
    r = inertia / oracles.J_TRUE
    p = dict(oracles.LUGRE)
    for k in ("fc_pos", "fc_neg", "fs_pos", "fs_neg", "fv", "sigma0", "sigma1"):
        p[k] = p[k] * r
    return p


def rotary_log(
    inertia: float, counts: int, *, bandwidth=15.0, paper_duration=4.0, seed=0, **ref_kw
):
    """``(log, truth)`` of the rigid LuGre joint of ``inertia`` [kg m^2] under a PD of
    ``bandwidth`` Hz (module docstring). ``truth``: inertia, bias, the LuGre parameters."""
    from scipy.integrate import solve_ivp

    p = rotary_params(inertia)
    t, qr, qdr, _ = oracles.issue_reference(paper_duration=paper_duration, **ref_kw)
    kp, kd = oracles.pd_gains(bandwidth, inertia=inertia)
    bias = 0.3 * p["fc_pos"]
    s0, s1, fv, vs, dl = p["sigma0"], p["sigma1"], p["fv"], p["vs"], p["delta"]
    rng = np.random.default_rng(seed)
    noise = 0.01 * p["fc_pos"]  # amplifier noise, in the plant (not in the log)

    def g_of(v):
        fc, fs = (p["fc_pos"], p["fs_pos"]) if v >= 0 else (p["fc_neg"], p["fs_neg"])
        return fc + (fs - fc) * np.exp(-((abs(v) / vs) ** dl))

    def rhs(_, x, u):
        q, v, z = x
        zd = v - s0 * abs(v) / g_of(v) * z
        return [v, (u - s0 * z - s1 * zd - fv * v - bias) / inertia, zd]

    dt = t[1] - t[0]
    # the amplifier noise as a piecewise-constant torque per 1 kHz period (in the plant only)
    w = noise * rng.standard_normal(len(t))

    def ref(tt):
        k = min(max(tt / dt, 0.0), len(t) - 1.000001)
        i = int(k)
        a = k - i
        return qr[i] + a * (qr[i + 1] - qr[i]), qdr[i] + a * (qdr[i + 1] - qdr[i]), w[i]

    def f(tt, x):
        q_r, qd_r, n = ref(tt)
        return rhs(tt, x, kp * (q_r - x[0]) + kd * (qd_r - x[1]) + n)

    sol = solve_ivp(
        f,
        (t[0], t[-1]),
        np.zeros(3),
        method="Radau",
        t_eval=t,
        rtol=1e-7,
        atol=[1e-10, 1e-9, 1e-12 * inertia / oracles.J_TRUE],
        max_step=1e-3,
    )
    assert sol.success, sol.message
    q, v = sol.y[0], sol.y[1]
    tau = kp * (qr - q) + kd * (qdr - v)
    q_log = oracles.quantize(q, counts)
    log = {"t": t, "q": q_log, "tau": tau, "q_ref": qr}
    return log, {"inertia": inertia, "bias": bias, "params": p}
