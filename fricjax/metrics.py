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


def default_chatter_bound(joint) -> float:
    """``CHATTER_FRACTION * torque_limit`` [N m] (1e-3 N m if the joint has no limit)."""
    lim = float(joint.torque_limit)
    return CHATTER_FRACTION * lim if math.isfinite(lim) else 1e-3
