"""Independent identification oracles (test-only code, not part of the package).

Logs of a servoed rigid joint from simulators that are *not* fricjax's own:

* :func:`mujoco_log`: a MuJoCo hinge joint (body inertia + ``armature``, ``damping``,
  ``frictionloss``), stiff (``solreffriction`` at its smallest stable time constant) or MuJoCo's
  default soft friction loss (the joint creeps below the friction level), stepped at 10 kHz;
  the PD servo runs at 1 kHz (zero-order hold) on MuJoCo's true state, amplifier torque noise
  enters the plant (not the log), a constant bias torque acts on the joint.
* :func:`lugre_log`: a LuGre joint with asymmetric Coulomb/static levels integrated by scipy's
  ``solve_ivp(method="Radau")`` (analytic Jacobian), a continuous PD servo on the true state;
  the logged torque carries the measurement noise.

Both log what a drive logs: the encoder position (quantized to ``counts`` per revolution) and the
commanded torque. The excitation (:func:`issue_reference`) is issue 17's: the paper's trajectory
started with a step of the reference velocity, constant-velocity holds from 0.002 to 0.5 rad/s
both ways, then small reversals. The true steady-state curve is measured on the simulator itself
(:func:`mujoco_steady_curve`: a stiff velocity servo, force averaged at steady state) or is the
LuGre model's static map.
"""

from __future__ import annotations

import numpy as np

J_TRUE = 0.05  # kg m^2 (body 0.04 + armature 0.01 for MuJoCo)


def _ramp_velocity(t, times, levels, ramp):
    """Piecewise-constant velocity levels switched at ``times`` with raised-cosine ramps."""
    qd = np.zeros_like(t)
    qdd = np.zeros_like(t)
    prev = 0.0
    for ts, lv in zip(times, levels):
        u = np.clip((t - ts) / ramp, 0.0, 1.0)
        qd += (lv - prev) * (0.5 - 0.5 * np.cos(np.pi * u))
        inside = (t > ts) & (t < ts + ramp)
        qdd += np.where(inside, (lv - prev) * 0.5 * np.pi / ramp * np.sin(np.pi * u), 0.0)
        prev = lv
    return qd, qdd


def issue_reference(
    dt=1e-3,
    *,
    paper_duration=10.0,
    speeds=(0.002, 0.005, 0.012, 0.03, 0.08, 0.2, 0.5),
    hold=1.0,
    ramp=0.25,
    reversal_amplitude=5e-4,
    reversal_frequency=2.0,
    reversal_cycles=4,
):
    """Issue 17's excitation: ``(t, q, qd, qdd)`` arrays.

    The paper's trajectory ``q = (1 - 0.1 s) sin(2 pi 0.1 s)`` from ``s = 0`` (reference velocity
    0.63 rad/s at once: a step for a joint at rest), then holds at ``+s, -s`` for each speed
    (``hold`` s, raised-cosine velocity ramps of ``ramp`` s), then ``reversal_cycles`` small
    sinusoidal reversals of ``reversal_amplitude`` rad.
    """
    w = 2 * np.pi * 0.1
    s = dt * np.arange(int(round(paper_duration / dt)))
    amp = 1 - 0.1 * s
    q1 = amp * np.sin(w * s)
    qd1 = -0.1 * np.sin(w * s) + amp * w * np.cos(w * s)
    qdd1 = -0.2 * w * np.cos(w * s) - amp * w**2 * np.sin(w * s)
    vel = []
    for v in speeds:
        vel += [v, -v]
    rest = 0.3
    times = rest + np.arange(len(vel)) * (hold + ramp)
    levels = np.append(vel, 0.0)
    times = np.append(times, times[-1] + ramp + hold)
    t2 = dt * np.arange(int(round((times[-1] + ramp + rest) / dt)))
    qd2, qdd2 = _ramp_velocity(t2, times, levels, ramp)
    q2 = q1[-1] + np.concatenate([[0.0], np.cumsum((qd2[1:] + qd2[:-1]) / 2 * dt)])
    fr = reversal_frequency
    t3 = dt * np.arange(int(round((reversal_cycles / fr + 0.6) / dt)))
    u = t3 - 0.3
    inside = (u > 0) & (u < reversal_cycles / fr)
    wr = 2 * np.pi * fr
    env = np.where(inside, np.sin(np.pi * u * fr / reversal_cycles) ** 2, 0.0)
    denv = np.where(
        inside, np.pi * fr / reversal_cycles * np.sin(2 * np.pi * u * fr / reversal_cycles), 0.0
    )
    d2env = np.where(
        inside,
        2 * (np.pi * fr / reversal_cycles) ** 2 * np.cos(2 * np.pi * u * fr / reversal_cycles),
        0.0,
    )
    A = reversal_amplitude
    sn, cs = np.sin(wr * u), np.cos(wr * u)
    q3 = q2[-1] + A * sn * env
    qd3 = A * (wr * cs * env + sn * denv)
    qdd3 = A * (-wr * wr * sn * env + 2 * wr * cs * denv + sn * d2env)
    q = np.concatenate([q1, q2, q3])
    qd = np.concatenate([qd1, qd2, qd3])
    qdd = np.concatenate([qdd1, qdd2, qdd3])
    t = dt * np.arange(len(q))
    return t, q, qd, qdd


def pd_gains(bandwidth, inertia=J_TRUE, zeta=0.8):
    """PD gains ``(kp, kd)`` for a closed-loop natural frequency of ``bandwidth`` Hz."""
    w = 2 * np.pi * bandwidth
    return inertia * w * w, 2 * zeta * inertia * w


def quantize(q, counts):
    res = 2 * np.pi / counts
    return np.round(q / res) * res


# ------------------------------------------------------------------------------ MuJoCo


def _mujoco_model(fc, fv, friction="stiff", timestep=1e-4):
    import mujoco

    # stiff: the smallest time constant MuJoCo accepts at this step (2 steps); soft: defaults
    solref = f'solreffriction="{2 * timestep:g} 1"' if friction == "stiff" else ""
    xml = f"""
<mujoco>
  <option timestep="{timestep:g}" gravity="0 0 0" integrator="implicitfast"/>
  <worldbody>
    <body name="link">
      <joint name="hinge" type="hinge" axis="0 0 1" armature="0.01" damping="{fv:g}"
             frictionloss="{fc:g}" {solref}/>
      <inertial pos="0 0 0" mass="1" diaginertia="0.02 0.02 {J_TRUE - 0.01:g}"/>
    </body>
  </worldbody>
</mujoco>"""
    return mujoco.MjModel.from_xml_string(xml)


def mujoco_log(
    *,
    friction="stiff",
    bandwidth=30.0,
    counts=2**17,
    noise=0.003,
    fc=0.3,
    fv=0.1,
    bias=0.08,
    seed=0,
    reference=None,
    **ref_kw,
):
    """A MuJoCo hinge-joint log under a 1 kHz PD servo: ``(log dict, truth dict)``.
    ``reference``: ``(t, q_ref, qd_ref)`` to play (default :func:`issue_reference`)."""
    import mujoco

    m = _mujoco_model(fc, fv, friction)
    d = mujoco.MjData(m)
    if reference is None:
        t, qr, qdr, _ = issue_reference(**ref_kw)
    else:
        t, qr, qdr = (np.asarray(x, float) for x in reference[:3])
    kp, kd = pd_gains(bandwidth)
    n_sub = int(round(1e-3 / m.opt.timestep))
    rng = np.random.default_rng(seed)
    q = np.empty(len(t))
    tau = np.empty(len(t))
    d.qfrc_applied[0] = -bias
    for k in range(len(t)):
        q[k] = d.qpos[0]
        tau[k] = kp * (qr[k] - d.qpos[0]) + kd * (qdr[k] - d.qvel[0])
        d.ctrl[:] = 0
        d.qfrc_applied[0] = tau[k] + noise * rng.standard_normal() - bias
        mujoco.mj_step(m, d, nstep=n_sub)
    log = {"t": t, "q": quantize(q, counts), "tau": tau}
    truth = {"inertia": J_TRUE, "bias": bias, "fc": fc, "fv": fv, "friction": friction}
    truth["curve"] = mujoco_steady_curve(m, bias=0.0)
    return log, truth


def mujoco_steady_curve(m, *, bias=0.0, speeds=None, hold=0.15):
    """The steady-state friction ``F(v)`` of MuJoCo model ``m``'s hinge, measured: a stiff
    velocity servo (with the previous speed's torque as feed-forward, so it does not stick)
    holds each speed for ``hold`` s; ``(v, F)`` are the mean velocity and mean servo torque
    (minus ``bias``) over its last third. Returns ``(v, F)`` sorted by ``v``."""
    import mujoco

    if speeds is None:
        speeds = np.geomspace(0.001, 0.6, 30)
    d = mujoco.MjData(m)
    dt = m.opt.timestep
    J = float(m.body_inertia[1][2] + m.dof_armature[0])
    kv = 0.2 * J / dt  # explicit velocity servo, time constant 5 steps
    out_v, out_f = [], []
    n = int(round(hold / dt))
    tail = n // 3
    for sign in (1.0, -1.0):
        ff = 0.0
        for s in sign * np.sort(speeds):
            mujoco.mj_resetData(m, d)
            d.qvel[0] = s
            vs, fs = [], []
            for k in range(n):
                f = ff + kv * (s - d.qvel[0])
                d.qfrc_applied[0] = f
                mujoco.mj_step(m, d)
                if k >= n - tail:
                    vs.append(d.qvel[0])
                    fs.append(f)
            # at steady state the servo torque is the friction (+ the bias it works against)
            out_v.append(np.mean(vs))
            out_f.append(np.mean(fs) - bias)
            ff = np.mean(fs)
    o = np.argsort(out_v)
    return np.asarray(out_v)[o], np.asarray(out_f)[o]


# ------------------------------------------------------------------------------ LuGre (Radau)

LUGRE = {
    "fc_pos": 0.25,
    "fc_neg": 0.18,
    "fs_pos": 0.36,
    "fs_neg": 0.27,
    "vs": 0.02,
    "delta": 2.0,
    "fv": 0.1,
    "sigma0": 2e4,
    "sigma1": 5.0,
}


def lugre_static(v, p=LUGRE):
    """The LuGre steady state: ``sign(v) g(v) + fv v`` with levels per side."""
    v = np.asarray(v, float)
    pos = v > 0
    fc = np.where(pos, p["fc_pos"], p["fc_neg"])
    fs = np.where(pos, p["fs_pos"], p["fs_neg"])
    g = fc + (fs - fc) * np.exp(-((np.abs(v) / p["vs"]) ** p["delta"]))
    return np.sign(v) * g + p["fv"] * v


def lugre_log(*, bandwidth=30.0, counts=2**17, noise=0.003, bias=0.08, seed=0, p=LUGRE, **ref_kw):
    """A LuGre joint with asymmetric levels, continuous PD servo, Radau: ``(log, truth)``."""
    from scipy.integrate import solve_ivp

    t, qr, qdr, _ = issue_reference(**ref_kw)
    kp, kd = pd_gains(bandwidth)
    J = J_TRUE
    s0, s1, fv, vs, dl = p["sigma0"], p["sigma1"], p["fv"], p["vs"], p["delta"]
    dt = t[1] - t[0]

    def ref(tt):
        k = min(max(tt / dt, 0.0), len(t) - 1.000001)
        i = int(k)
        a = k - i
        return qr[i] + a * (qr[i + 1] - qr[i]), qdr[i] + a * (qdr[i + 1] - qdr[i])

    def g_of(v):
        if v >= 0:
            fc, fs = p["fc_pos"], p["fs_pos"]
        else:
            fc, fs = p["fc_neg"], p["fs_neg"]
        return fc + (fs - fc) * np.exp(-((abs(v) / vs) ** dl))

    def rhs(tt, x):
        q, v, z = x
        q_r, qd_r = ref(tt)
        u = kp * (q_r - q) + kd * (qd_r - v)
        zd = v - s0 * abs(v) / g_of(v) * z
        F = s0 * z + s1 * zd + fv * v
        return [v, (u - F - bias) / J, zd]

    def jac(tt, x):
        q, v, z = x
        g = g_of(v)
        h = 1e-7 * max(abs(v), 1e-6)
        dadv = (s0 * abs(v + h) / g_of(v + h) - s0 * abs(v - h) / g_of(v - h)) / (2 * h)
        a = s0 * abs(v) / g
        dzd_dv = 1 - dadv * z
        dzd_dz = -a
        dF_dv = s1 * dzd_dv + fv
        dF_dz = s0 + s1 * dzd_dz
        return [[0, 1, 0], [-kp / J, (-kd - dF_dv) / J, -dF_dz / J], [0, dzd_dv, dzd_dz]]

    sol = solve_ivp(
        rhs,
        (t[0], t[-1]),
        [0.0, 0.0, 0.0],
        method="Radau",
        t_eval=t,
        jac=jac,
        rtol=1e-7,
        atol=[1e-10, 1e-9, 1e-12],
        max_step=2e-3,
    )
    assert sol.success, sol.message
    q, v = sol.y[0], sol.y[1]
    tau = kp * (qr - q) + kd * (qdr - v)
    rng = np.random.default_rng(seed)
    log = {"t": t, "q": quantize(q, counts), "tau": tau + noise * rng.standard_normal(len(t))}
    vv = np.concatenate([-np.geomspace(0.001, 0.6, 40)[::-1], np.geomspace(0.001, 0.6, 40)])
    truth = {"inertia": J, "bias": bias, "curve": (vv, lugre_static(vv, p)), "params": dict(p)}
    return log, truth


# ------------------------------------------------------------------------------ issue 27 joints
# A gravity-loaded link and a two-mass compliant joint (MuJoCo), the sharp-Coulomb rigid joint.


def _pd_servo_log(m, t, qr, qdr, kp, kd, noise, counts, seed, n_sub):
    """Run MuJoCo model ``m`` under a 1 kHz PD servo on dof 0 (zero-order hold; amplifier
    noise into the plant, not the log): ``{"t", "q", "tau"}`` with ``q`` quantized."""
    import mujoco

    d = mujoco.MjData(m)
    rng = np.random.default_rng(seed)
    q = np.empty(len(t))
    tau = np.empty(len(t))
    for k in range(len(t)):
        q[k] = d.qpos[0]
        tau[k] = kp * (qr[k] - d.qpos[0]) + kd * (qdr[k] - d.qvel[0])
        d.qfrc_applied[0] = tau[k] + noise * rng.standard_normal()
        mujoco.mj_step(m, d, nstep=n_sub)
    return {"t": t, "q": quantize(q, counts), "tau": tau}


def gravity_log(
    *,
    mgl=2.0,
    inertia=0.08,
    q0=0.4,
    fc=0.3,
    fv=0.15,
    bandwidth=25.0,
    counts=2**16,
    noise=0.005,
    seed=5,
    timestep=1e-4,
    **ref_kw,
):
    """A MuJoCo link on a horizontal hinge (gravity ``-z``, axis ``y``): the centre of mass at
    ``l`` from the axis gives the load ``m g l sin(q + q0)`` (``q0``: the zero of the encoder
    away from the horizontal); total inertia ``inertia`` about the hinge (body + armature),
    stiff friction loss ``fc`` and damping ``fv``. 1 kHz PD servo (no gravity feed-forward).
    Returns ``(log, truth)``."""
    import mujoco

    g = 9.81
    mass = 1.0
    ll = mgl / (mass * g)
    i_com = 0.01
    arm = inertia - i_com - mass * ll * ll
    assert arm > 0
    # encoder q = hinge angle - q0... the hinge's own zero: the link at angle q0 above +x
    cx, cz = ll * np.cos(q0), -ll * np.sin(q0)
    # MuJoCo: rotation by q about +y takes x to -z; the gravity torque about +y of a mass at
    # (x, z) is m g x: with the COM at angle phi below +x after rotation, m g l cos(q + phi)
    xml = f"""
<mujoco>
  <option timestep="{timestep:g}" gravity="0 0 -{g}" integrator="implicitfast"/>
  <worldbody>
    <body name="link">
      <joint name="hinge" type="hinge" axis="0 1 0" armature="{arm:.10g}" damping="{fv:g}"
             frictionloss="{fc:g}" solreffriction="{2 * timestep:g} 1"/>
      <inertial pos="{cx:.10g} 0 {cz:.10g}" mass="{mass:g}" diaginertia="{i_com} {i_com} {i_com}"/>
    </body>
  </worldbody>
</mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    t, qr, qdr, _ = issue_reference(**ref_kw)
    kp, kd = pd_gains(bandwidth, inertia)
    log = _pd_servo_log(m, t, qr, qdr, kp, kd, noise, counts, seed, int(round(1e-3 / timestep)))
    # the gravity torque the drive works against at q, from MuJoCo itself (qfrc_bias at rest)
    d = mujoco.MjData(m)
    qs = np.linspace(-np.pi, np.pi, 73)
    gt = []
    for qq in qs:
        d.qpos[0], d.qvel[0] = qq, 0.0
        mujoco.mj_forward(m, d)
        gt.append(float(d.qfrc_bias[0]))
    truth = {
        "inertia": inertia,
        "mgl": mgl,
        "fc": fc,
        "fv": fv,
        "load_q": qs,
        "load_tau": np.asarray(gt),
    }
    return log, truth


def compliant_log(
    *,
    motor_inertia=0.01,
    link_inertia=0.02,
    resonance=35.0,
    zeta=0.05,
    fc=0.3,
    fv=0.1,
    bandwidth=25.0,
    counts=2**18,
    noise=0.003,
    seed=6,
    timestep=1e-4,
    **ref_kw,
):
    """A MuJoCo two-mass joint: a motor body (inertia ``motor_inertia``, friction loss ``fc``,
    damping ``fv``, the encoder and the drive torque) and a link body on a spring hinge
    (stiffness for a first resonance ``resonance`` Hz, damping ratio ``zeta``); 1 kHz PD on the
    motor position (gains for the total inertia). Returns ``(log, truth)``."""
    Jm, Jl = motor_inertia, link_inertia
    w = 2 * np.pi * resonance
    k = w * w / (1 / Jm + 1 / Jl)
    c = 2 * zeta * np.sqrt(k * Jm * Jl / (Jm + Jl))
    import mujoco

    xml = f"""
<mujoco>
  <option timestep="{timestep:g}" gravity="0 0 0" integrator="implicitfast"/>
  <worldbody>
    <body name="motor">
      <joint name="m" type="hinge" axis="0 0 1" damping="{fv:g}" frictionloss="{fc:g}"
             solreffriction="{2 * timestep:g} 1"/>
      <inertial pos="0 0 0" mass="1" diaginertia="0.01 0.01 {Jm:.10g}"/>
      <body name="link">
        <joint name="spring" type="hinge" axis="0 0 1" stiffness="{k:.10g}" damping="{c:.10g}"/>
        <inertial pos="0 0 0" mass="1" diaginertia="0.01 0.01 {Jl:.10g}"/>
      </body>
    </body>
  </worldbody>
</mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    t, qr, qdr, _ = issue_reference(**ref_kw)
    kp, kd = pd_gains(bandwidth, Jm + Jl)
    log = _pd_servo_log(m, t, qr, qdr, kp, kd, noise, counts, seed, int(round(1e-3 / timestep)))
    truth = {
        "inertia": Jm + Jl,
        "motor_inertia": Jm,
        "resonance": resonance,
        "antiresonance": np.sqrt(k / Jl) / (2 * np.pi),
        "fc": fc,
        "fv": fv,
    }
    return log, truth
