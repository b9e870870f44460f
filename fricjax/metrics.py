"""Scores of a closed-loop run: RMS tracking error and torque chatter (``score``, ``chatter``), the
default chatter bound.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from fricjax.controllers.pd_control import PDGains
from fricjax.design.sampled_model import KINDS, sampled_model
from fricjax.friction import StribeckParams
from fricjax.plant import rigid, total_inertia
from fricjax.simulate import Trajectory, rms_error

#: Default chatter bound relative to the joint's torque limit (0.2% of rated torque per
#: sample, about 4x the chatter of PD with Table II gains on the built-in joint).
CHATTER_FRACTION = 0.002


def chatter(traj: Trajectory, t0: float = 0.5):
    """RMS of ``tau_cmd[k] - tau_cmd[k-1]`` over ``t >= t0`` [N m] (leading batch axes kept)."""
    d = jnp.diff(traj.tau_cmd, axis=-1)
    mask = traj.t[..., 1:] >= t0 - 1e-9
    return jnp.sqrt(jnp.sum(jnp.where(mask, d * d, 0.0), axis=-1) / jnp.sum(mask, axis=-1))


class Score(NamedTuple):
    """Figures of one run."""

    rms: float  # RMS tracking error [rad]
    chatter: float  # RMS torque first difference [N m]
    diverged: bool
    saturated: float  # fraction of periods with the command above the torque limit


def score(traj: Trajectory, t0: float = 0.5) -> Score:
    """The :class:`Score` of a trajectory (concrete floats)."""
    return Score(
        float(rms_error(traj, t0)),
        float(chatter(traj, t0)),
        bool(traj.status.diverged),
        float(traj.status.saturated_fraction),
    )


#: With a reference, the bound is at least this multiple of the chatter that the acceleration
#: feed-forward alone commands on it (:func:`feedforward_chatter`).
FEEDFORWARD_MARGIN = 1.5


def feedforward_chatter(joint, reference, t0: float = 0.5) -> float:
    """``J rms(qdd_ref[k] - qdd_ref[k-1])`` over ``t >= t0`` [N m or N]: the chatter of the
    acceleration feed-forward of the joint's total inertia ``J`` on ``reference``, which every
    controller with that feed-forward commands and no feedback removes (a log's ``q_ref``
    differentiated twice, e.g. EMPS: 1.3 N against a 0.46 N fraction of its limit)."""

    t, qdd = np.asarray(reference.t, float), np.asarray(reference.qdd, float)
    mask = t[1:] >= t0 - 1e-9
    d = np.diff(qdd)[mask]
    return float(total_inertia(joint)) * float(np.sqrt(np.mean(d * d))) if d.size else 0.0


def default_chatter_bound(joint, reference=None, t0: float = 0.5) -> float:
    """``CHATTER_FRACTION * torque_limit`` [N m] (1e-3 N m if the joint has no limit); with a
    ``reference``, at least :data:`FEEDFORWARD_MARGIN` times :func:`feedforward_chatter` on it
    (a bound below what the feed-forward itself commands can be met by no controller; on the
    built-in joint and the paper's reference the feed-forward's is 2e-6 N m, so the fraction
    holds)."""
    lim = float(joint.torque_limit)
    bound = CHATTER_FRACTION * lim if math.isfinite(lim) else 1e-3
    if reference is not None:
        bound = max(bound, FEEDFORWARD_MARGIN * feedforward_chatter(joint, reference, t0))
    return bound


# --- the bound a user's drive sets (an identified joint) ----------------------------------

#: Phase lag [rad] the drive's delay, zero-order hold, velocity filter and current lag may take
#: at the design bandwidth (:func:`design_bandwidth`): 30 degrees, leaving a PD of damping
#: :data:`DESIGN_DAMPING` about 35 degrees of phase margin.
PHASE_BUDGET = math.pi / 6
#: Damping ratio of the design loop (:func:`loop_chatter`).
DESIGN_DAMPING = 0.7


def _drive_phase(joint, dt: float, w: float) -> float:
    """Phase lag [rad] at ``w`` [rad/s] of the drive of ``joint`` sampled at ``dt`` [s]: the
    delay and the zero-order hold ``w dt (delay + 1/2)``, the velocity filter ``atan(w /
    w_f)``, the current lag ``atan(w tau)``."""
    wf = 2 * math.pi * float(joint.sensor.velocity_cutoff)
    lag = w * dt * (float(joint.delay) + 0.5) + math.atan(float(joint.current_lag) * w)
    return lag + (math.atan(w / wf) if math.isfinite(wf) else 0.0)


def design_bandwidth(joint, dt: float = 1e-3) -> float:
    """The loop bandwidth [rad/s] the drive allows: the frequency at which its phase lag
    (:func:`_drive_phase`) reaches :data:`PHASE_BUDGET`, by bisection below Nyquist (1 kHz,
    one-sample delay, 200 Hz filter: 215 rad/s, 34 Hz)."""
    lo, hi = 0.0, math.pi / dt
    if _drive_phase(joint, dt, hi) <= PHASE_BUDGET:
        return hi
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _drive_phase(joint, dt, mid) < PHASE_BUDGET else (lo, mid)
    return lo


def loop_chatter(joint, dt: float = 1e-3, bandwidth: float | None = None) -> float:
    """RMS of ``tau_cmd[k] - tau_cmd[k-1]`` [N m or N] that the encoder step (white, variance
    ``step^2 / 12``) and the effort noise (``torque_noise`` RMS per period) force on a PD of
    ``bandwidth`` [rad/s] (default :func:`design_bandwidth`): ``kp = J w^2``, ``kd = 2 zeta J
    w`` (``zeta`` :data:`DESIGN_DAMPING`, ``J`` the total inertia) on the sampled loop the
    simulator runs (:func:`fricjax.design.sampled_model.sampled_model`: the velocity filter, delay
    and lag) at the joint's rigid mechanics with its viscous friction only (the Coulomb, static and
    bristle terms removed: the noise loop, not an operating point). The H2 norm of the noise
    channels to the first difference, by its discrete Lyapunov equation (Smith's doubling)."""

    J = float(total_inertia(joint))
    w = design_bandwidth(joint, dt) if bandwidth is None else float(bandwidth)
    fr = joint.friction
    fv = float(getattr(getattr(fr, "stribeck", fr), "fv", 0.0))
    j = rigid(joint)._replace(
        inertia=J, friction=StribeckParams.symmetric(0.0, 0.0, 1.0, 2.0, fv), bias=0.0
    )
    m = sampled_model(j, KINDS["pd"].lti(_pd_template(J), 0.0, dt), 0.0, dt)
    K = np.array([[-J * w * w, -2 * DESIGN_DAMPING * J * w]])
    A = m.closed(K)
    if np.max(np.abs(np.linalg.eigvals(A))) >= 1.0:
        return math.inf
    Bn = m.Bw[:, :2]
    # X = A X A' + Bn Bn' by doubling (sums only: the states span 1e-8 m to 1e6 N, where a
    # direct solve is ill-conditioned)
    X, Ak = Bn @ Bn.T, A
    for _ in range(60):
        X = X + Ak @ X @ Ak.T
        Ak = Ak @ Ak
        if np.max(np.abs(Ak)) < 1e-15:
            break
    Cz = m.Cd + m.Dd @ K @ m.C
    return float(np.sqrt(max(float((Cz @ X @ Cz.T)[0, 0]), 0.0)))


def _pd_template(J: float):

    return PDGains(0.0, 0.0, ff_inertia=J)


def drive_chatter_bound(joint, reference=None, *, dt: float = 1e-3, t0: float = 0.5) -> float:
    """The chatter bound [N m or N] of a user's drive: ``loop + ff``, the chatter the drive's
    encoder step and effort noise force on a loop of its design bandwidth
    (:func:`loop_chatter`) plus the chatter the acceleration feed-forward commands on
    ``reference`` (:func:`feedforward_chatter`). The sum, not the RMS sum ``sqrt(loop^2 +
    ff^2)`` of uncorrelated parts: the feedback's answer to the reference (the tracking error
    at its accelerations and reversals) is correlated with the feed-forward, and the sum is the
    bound of the RMS of the two whatever their correlation. No limit guessed from a log enters
    it."""
    loop = loop_chatter(joint, dt)
    ff = 0.0 if reference is None else feedforward_chatter(joint, reference, t0)
    return float(loop + ff)
