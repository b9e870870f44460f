"""Scores of a closed-loop run: RMS tracking error and torque chatter (``score``, ``chatter``), the
default chatter bound.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax.numpy as jnp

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
    import numpy as np

    from fricjax.plant import total_inertia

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
