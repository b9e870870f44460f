"""The identification experiment: a reference a user plays on a real joint, whose log
``fricjax identify`` reads (``fricjax experiment --out reference.csv``).

Pieces, in order (each starts and ends at rest, so they join smoothly; positions relative to
the start):

1. **inertia**: velocity pulses ``+-v_max`` with short raised-cosine ramps (``accel_time`` s):
   large accelerations at speeds where the friction is a smooth function of ``v``, the data
   that identify's inertia fit (:func:`fricjax.identify.inertia.fit_inertia`) lives on;
2. **paper**: the paper's trajectory ``q = A (1 - 0.1 s) sin(2 pi 0.1 s)`` with its smooth
   warm-up (``A`` scaled to the travel), the motion the controllers are scored on;
3. **holds**: constant-velocity holds at ``+s, -s`` for log-spaced speeds ``v_min..v_max``
   (Stribeck data; each hold lasts ``hold`` s, shortened to stay within the travel);
4. **reversals**: small sinusoidal reversals (presliding / Dahl data, ``sigma0``).

Columns: ``t, q_ref, qd_ref, qdd_ref`` (the reference) and ``q, tau`` left empty (NaN in NPZ,
empty in CSV) for the user to fill with the measured position and the commanded effort; the
filled file is a log for ``fricjax identify`` (which reads ``t, q, tau``).
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np

from fricjax.errors import ParameterError, message, require_positive
from fricjax.io import write_atomic
from fricjax.reference import paper_reference


class Experiment(NamedTuple):
    """The reference ``(n,)`` arrays and the piece each sample belongs to."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    piece: np.ndarray  # (n,) int: 0 inertia, 1 paper, 2 holds, 3 reversals, -1 rest
    speeds: np.ndarray  # the hold speeds [rad/s]


def _velocity_profile(levels, durations, ramp, dt):
    """Velocity levels held ``durations`` s, raised-cosine ramps of ``ramp`` s between them,
    from and back to rest; returns ``(q, qd, qdd)``."""
    segs_v, segs_a = [], []
    prev = 0.0
    nr = max(2, int(round(ramp / dt)))
    u = (np.arange(nr) + 0.5) / nr
    for lv, T in zip(list(levels) + [0.0], list(durations) + [0.0]):
        segs_v.append(prev + (lv - prev) * (0.5 - 0.5 * np.cos(np.pi * u)))
        segs_a.append((lv - prev) * 0.5 * np.pi / ramp * np.sin(np.pi * u))
        nh = int(round(T / dt))
        segs_v.append(np.full(nh, lv))
        segs_a.append(np.zeros(nh))
        prev = lv
    qd = np.concatenate(segs_v)
    qdd = np.concatenate(segs_a)
    q = np.concatenate([[0.0], np.cumsum((qd[1:] + qd[:-1]) / 2 * dt)])
    return q, qd, qdd


def identification_experiment(
    *,
    v_min: float = 0.002,
    v_max: float = 0.5,
    travel: float = 2.0,
    speeds: int = 9,
    hold: float = 2.0,
    accel_time: float = 0.1,
    reversal_amplitude: float = 2e-4,
    reversal_frequency: float = 1.0,
    reversal_cycles: int = 4,
    paper: bool = True,
    rest: float = 0.5,
    dt: float = 1e-3,
) -> Experiment:
    """The reference of the module docstring. ``v_min, v_max`` [rad/s] (m/s for a prismatic
    axis): the slowest and fastest hold speed; ``travel`` [rad]: the largest excursion allowed
    from the start position; ``speeds``: number of hold speeds (log-spaced); ``hold`` [s]: the
    hold duration (at least 1 s recommended, longer for a coarse encoder: a hold should cover
    20 encoder counts); ``accel_time`` [s]: the ramp time of the inertia pulses;
    ``reversal_amplitude`` [rad], ``reversal_frequency`` [Hz], ``reversal_cycles``: the small
    reversals; ``paper``: include the paper's trajectory; ``rest`` [s] between pieces;
    ``dt`` [s]: the sampling period."""
    for name, x in (
        ("v_min", v_min),
        ("v_max", v_max),
        ("travel", travel),
        ("hold", hold),
        ("accel_time", accel_time),
        ("dt", dt),
        ("reversal_frequency", reversal_frequency),
    ):
        require_positive(name, x)
    if v_min >= v_max:
        raise ParameterError(
            message("v_min", f"a speed below v_max = {v_max:g}", v_min, "pass a lower --v-min")
        )
    if speeds < 2:
        raise ParameterError(message("speeds", "at least 2", speeds, "pass --speeds 9"))
    parts_q, parts_qd, parts_qdd, parts_p = [], [], [], []

    def add(q, qd, qdd, tag):
        q0 = parts_q[-1][-1] if parts_q else 0.0
        parts_q.append(q0 + q)
        parts_qd.append(qd)
        parts_qdd.append(qdd)
        parts_p.append(np.full(len(q), tag))
        nr = int(round(rest / dt))
        parts_q.append(np.full(nr, q0 + q[-1]))
        parts_qd.append(np.zeros(nr))
        parts_qdd.append(np.zeros(nr))
        parts_p.append(np.full(nr, -1))

    add(np.zeros(1), np.zeros(1), np.zeros(1), -1)
    # 1. inertia: pulses +v, -v, -v, +v (back to the start), each covering <= travel / 2
    vp = v_max
    T = max(min(travel / 2 / vp - accel_time, 0.5), 0.0)
    q, qd, qdd = _velocity_profile(
        [vp, 0.0, -vp, 0.0, -vp, 0.0, vp], [T, 0.0] * 3 + [T], accel_time, dt
    )
    add(q, qd, qdd, 0)
    # 2. the paper's trajectory (amplitude scaled so its excursion stays within the travel)
    if paper:
        ref = paper_reference(dt)
        q1 = np.asarray(ref.q) - float(ref.q[0])
        A = min(1.0, 0.95 * travel / float(np.max(np.abs(q1))))
        q, qd, qdd = A * q1, A * np.asarray(ref.qd), A * np.asarray(ref.qdd)
        add(q, qd, qdd, 1)
    # 3. holds at +s, -s (each hold within the travel)
    sp = np.geomspace(v_min, v_max, speeds)
    lv, du = [], []
    room = travel - abs(parts_q[-1][-1])  # the holds go +s first, from where the paper ended
    ramp = max(accel_time, 0.2)
    for s in sp:
        th = max(min(hold, 0.9 * room / s - 2 * ramp), 0.05)  # the ramps move too
        lv += [s, -s]
        du += [th, th]
    q, qd, qdd = _velocity_profile(lv, du, ramp, dt)
    add(q, qd, qdd, 2)
    # 4. small reversals with a one-period fade in and out
    A, f, c = reversal_amplitude, reversal_frequency, reversal_cycles
    t = dt * np.arange(int(round(c / f / dt)) + 1)
    w = 2 * np.pi * f
    env = np.sin(np.pi * t * f / c) ** 2
    denv = np.pi * f / c * np.sin(2 * np.pi * t * f / c)
    ddenv = 2 * (np.pi * f / c) ** 2 * np.cos(2 * np.pi * t * f / c)
    sn, cs = np.sin(w * t), np.cos(w * t)
    add(
        A * sn * env,
        A * (w * cs * env + sn * denv),
        A * (-w * w * sn * env + 2 * w * cs * denv + sn * ddenv),
        3,
    )
    q = np.concatenate(parts_q)
    qd = np.concatenate(parts_qd)
    qdd = np.concatenate(parts_qdd)
    piece = np.concatenate(parts_p).astype(int)
    t = dt * np.arange(len(q))
    return Experiment(t, q, qd, qdd, piece, sp)


def write_reference(path, exp: Experiment) -> None:
    """Write ``exp`` as CSV (``.csv``: columns ``t,q_ref,qd_ref,qdd_ref,q,tau``, the last two
    empty) or NPZ (``.npz``: ``q``, ``tau`` NaN), atomically."""

    def write(tmp):
        if Path(path).suffix.lower() == ".npz":
            nan = np.full(len(exp.t), np.nan)
            with open(tmp, "wb") as fh:
                np.savez(fh, t=exp.t, q_ref=exp.q, qd_ref=exp.qd, qdd_ref=exp.qdd, q=nan, tau=nan)
        else:
            with open(tmp, "w") as fh:
                fh.write("t,q_ref,qd_ref,qdd_ref,q,tau\n")
                for row in zip(exp.t, exp.q, exp.qd, exp.qdd):
                    fh.write("{:.6f},{:.9g},{:.9g},{:.9g},,\n".format(*row))

    write_atomic(path, write)
