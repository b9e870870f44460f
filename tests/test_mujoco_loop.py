"""Closed loop against an independent simulator: fricjax's controllers driving MuJoCo.

The built-in joint's mechanics in MuJoCo: two nested hinges (the motor hinge on the ground, the
link hinge on the motor, so the inner coordinate is ``q_link - q``: the gear spring and damper
are that hinge's ``stiffness``/``damping``), motor and link inertias about the axis, no gravity,
the position ripple as an applied torque. Coulomb-only friction in both: MuJoCo's
``frictionloss`` with a stiff ``solreffriction``, fricjax's Dahl model (Coulomb level, a stiff
presliding spring). MuJoCo steps at the fricjax sub-step (0.1 ms). The controller runs through
:class:`fricjax.runner.Runner`, the drive and sensor through :class:`fricjax.runner.SimulatedDrive`
(the public :mod:`fricjax.drive` stage: encoder, filter, delay, limit, the same noise sequence,
current lag). Target: the RMS tracking error within 0.5% of :func:`fricjax.simulate.simulate`.
"""

import importlib.resources
import math

import jax
import numpy as np
import pytest

from fricjax.controllers import TABLE2_PD, controller_for, table2_proposed
from fricjax.controllers.presets import table2_dob
from fricjax.drive import drive_of
from fricjax.friction import DahlParams, StribeckParams
from fricjax.plant import paper_joint
from fricjax.reference import paper_reference
from fricjax.runner import Runner, SimulatedDrive, load_gains
from fricjax.simulate import rms_error, simulate

mujoco = pytest.importorskip("mujoco")

FC = 0.042  # the built-in joint's Coulomb level [N m]
#: Coulomb friction with a stiff presliding spring (1e5 N m/rad: 0.4 urad of presliding).
JOINT = paper_joint(friction=DahlParams(1e5, FC))
FREE = paper_joint(friction=StribeckParams.symmetric(1e-12, 1e-12, 0.02, 2.0, 0.0))
DT, SUBSTEPS = 1e-3, 10
REF = paper_reference(duration=2.0)
KEY = jax.random.PRNGKey(0)
#: The shipped gains of the fair comparison's seeds (tuned nominally, fricjax.compare).
TUNED_GAINS_PATH = importlib.resources.files("fricjax") / "data" / "tuned_gains.json"


def _gains(name):
    tuned = {k: load_gains(TUNED_GAINS_PATH, k) for k in ("pd", "dob", "proposed")}
    return {
        "pd": TABLE2_PD,
        "dob": table2_dob(JOINT),
        "proposed": table2_proposed(paper_joint()),
        "tuned_pd": tuned["pd"],
        "tuned_dob": tuned["dob"],
        "tuned_proposed": tuned["proposed"],
        "gradient_tuned": load_gains(TUNED_GAINS_PATH.parent / "gradient_tuned.json"),
    }[name]


def mujoco_model(joint, frictionloss):
    tr = joint.transmission
    jm, jl = repr(float(joint.inertia)), repr(float(tr.link_inertia))
    xml = f"""
<mujoco>
  <option timestep="{DT / SUBSTEPS!r}" gravity="0 0 0" integrator="Euler"/>
  <worldbody>
    <body name="motor">
      <joint name="motor" type="hinge" axis="0 0 1" frictionloss="{frictionloss!r}"
             solreffriction="{2 * DT / SUBSTEPS!r} 1"/>
      <inertial pos="0 0 0" mass="1" diaginertia="{jm} {jm} {jm}"/>
      <body name="link">
        <joint name="gear" type="hinge" axis="0 0 1" stiffness="{float(tr.stiffness)!r}"
               damping="{float(tr.damping)!r}"/>
        <inertial pos="0 0 0" mass="1" diaginertia="{jl} {jl} {jl}"/>
      </body>
    </body>
  </worldbody>
</mujoco>"""
    return mujoco.MjModel.from_xml_string(xml)


def mujoco_loop(joint, gains, frictionloss):
    """The loop a user writes around another simulator; returns the true motor positions."""
    m = mujoco_model(joint, frictionloss)
    d = mujoco.MjData(m)
    t, q_ref, qd_ref, qdd_ref = (np.asarray(x) for x in REF)
    drive = SimulatedDrive(drive_of(joint), dt=DT, substeps=SUBSTEPS)
    noise = drive.noise(KEY, len(t))  # the sequence simulate draws from KEY
    runner = Runner(gains, dt=DT)
    d.qpos[:] = [q_ref[0], 0.0]
    d.qvel[:] = [qd_ref[0], 0.0]
    drive.reset(q_ref[0], qd_ref[0])
    amp, period = float(joint.ripple_amplitude), float(joint.ripple_period)
    qs = np.empty(len(t))
    for k in range(len(t)):
        qs[k] = d.qpos[0]
        q_meas, qd_meas = drive.sense(d.qpos[0])  # 1. encoder, velocity filter
        tau_cmd = runner.step(t[k], q_meas, qd_meas, q_ref[k], qd_ref[k], qdd_ref[k])  # 2.
        for tau_m in drive.act(tau_cmd, noise[k]):  # 3.-6. delay, limit, noise, current lag
            d.qfrc_applied[0] = tau_m - amp * math.sin(2 * math.pi * d.qpos[0] / period)
            mujoco.mj_step(m, d)
    return qs


def _compare(joint, gains, frictionloss):
    tr = simulate(joint, controller_for(gains), gains, REF, dt=DT, substeps=SUBSTEPS, key=KEY)
    qs = mujoco_loop(joint, gains, frictionloss)
    mask = np.asarray(REF.t) >= 0.5 - 1e-9
    rms_mj = float(np.sqrt(np.mean((qs[mask] - np.asarray(REF.q)[mask]) ** 2)))
    rms_fj = float(rms_error(tr))
    assert not bool(tr.status.diverged) and np.all(np.isfinite(qs))
    return rms_fj, rms_mj, float(np.max(np.abs(qs - np.asarray(tr.q))))


SLOW = pytest.mark.slow


@pytest.mark.parametrize(
    "name",
    [
        "tuned_dob",
        pytest.param("pd", marks=SLOW),
        pytest.param("dob", marks=SLOW),
        pytest.param("proposed", marks=SLOW),
        pytest.param("tuned_pd", marks=SLOW),
        pytest.param("tuned_proposed", marks=SLOW),
        pytest.param("gradient_tuned", marks=SLOW),
    ],
)
def test_mujoco_rms_within_half_a_percent(name):
    rms_fj, rms_mj, _ = _compare(JOINT, _gains(name), FC)
    assert abs(rms_mj / rms_fj - 1) < 5e-3, (name, rms_fj, rms_mj)


@pytest.mark.slow
def test_mujoco_without_friction_agrees_closely():
    """Friction off: only the integrators differ (explicit midpoint against MuJoCo's Euler)."""
    rms_fj, rms_mj, dq = _compare(FREE, _gains("tuned_dob"), 0.0)
    assert abs(rms_mj / rms_fj - 1) < 1e-3, (rms_fj, rms_mj)
