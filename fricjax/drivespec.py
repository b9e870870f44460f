"""A drive stated once: the drive stage (:class:`fricjax.drive.Drive`) plus what a simulation of
the user's axis needs besides it (control rate, joint kind, rigid or compliant), its JSON form
``drive.json`` (``"format": "fricjax.drive/1"``, docs/formats.md), the unit names of a joint kind,
and what a log shows of its drive (:func:`drive_from_log`).

Every field defaults to today's behaviour of a :class:`fricjax.plant.Joint` (no limit, no noise,
no delay, no lag, a 2^20 counts/rev encoder, a 200 Hz velocity filter) at a 1 kHz control rate on
a rigid revolute joint. Units follow ``kind``: rad, rad/s, N m for ``"revolute"``; m, m/s, N for
``"prismatic"``. The encoder is stated by its position quantum ``encoder_step`` [rad or m]
(``counts_per_rev = 2 pi / encoder_step``; 0: a perfect encoder).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from fricjax import formats
from fricjax.drive import Drive
from fricjax.errors import DataError, ParameterError, message
from fricjax.io import NonNumeric, read_csv
from fricjax.reference import Reference, paper_reference
from fricjax.sensor import Sensor

FORMAT = formats.tag("drive")
KINDS = formats.DRIVE["optional"]["kind"]["enum"]


class DriveSpec(NamedTuple):
    """The user's drive (units follow ``kind``)."""

    kind: str = "revolute"  # "revolute" (rad, N m) or "prismatic" (m, N)
    effort_limit: float = math.inf  # |tau| <= effort_limit [N m or N]; inf: none
    dt: float = 1e-3  # control period [s]
    delay: float = 0.0  # computation delay, 0 or 1 [samples]
    encoder_step: float = 2 * math.pi / 2.0**20  # position quantum [rad or m]; 0: perfect
    velocity_cutoff: float = 200.0  # first-order velocity filter cut-off [Hz]; inf: none
    effort_noise: float = 0.0  # amplifier noise RMS per period [N m or N]
    current_lag: float = 0.0  # current-loop time constant [s]
    compliant: bool = False  # the joint has a gear spring (link inertia, stiffness)


def units(kind: str) -> dict:
    """Unit names of a joint kind: ``q``, ``qd``, ``qdd``, ``effort``, ``stiffness`` (sigma0),
    ``damping`` (d0, viscous), ``inertia``, ``gamma`` (position per effort)."""
    if kind == "prismatic":
        return {
            "q": "m",
            "qd": "m/s",
            "qdd": "m/s^2",
            "effort": "N",
            "stiffness": "N/m",
            "damping": "N s/m",
            "inertia": "kg",
            "gamma": "m/N",
        }
    return {
        "q": "rad",
        "qd": "rad/s",
        "qdd": "rad/s^2",
        "effort": "N m",
        "stiffness": "N m/rad",
        "damping": "N m s/rad",
        "inertia": "kg m^2",
        "gamma": "rad/(N m)",
    }


def counts_per_rev(spec: DriveSpec) -> float:
    """The :class:`fricjax.sensor.Sensor` count for ``encoder_step`` (inf for a perfect one)."""
    return math.inf if spec.encoder_step <= 0 else 2 * math.pi / spec.encoder_step


def to_drive(spec: DriveSpec):
    """The :class:`fricjax.drive.Drive` stage of ``spec``."""

    return Drive(
        spec.effort_limit,
        spec.effort_noise,
        spec.delay,
        spec.current_lag,
        Sensor(counts_per_rev(spec), spec.velocity_cutoff),
    )


def apply_drive(joint, spec: DriveSpec):
    """``joint`` with the drive of ``spec`` (limit, noise, delay, lag, sensor); a compliant
    transmission is dropped when ``spec`` says the drive is rigid."""
    d = to_drive(spec)
    j = joint._replace(
        torque_limit=d.effort_limit,
        torque_noise=d.effort_noise,
        delay=d.delay,
        current_lag=d.current_lag,
        sensor=d.sensor,
    )
    return j if spec.compliant else j._replace(transmission=None)


def drive_to_json(spec: DriveSpec, notes=None) -> dict:
    """``drive.json`` content (inf written as the string ``"inf"``)."""
    d = {"format": FORMAT}
    for k, v in spec._asdict().items():
        d[k] = "inf" if isinstance(v, float) and math.isinf(v) else v
    d["units"] = units(spec.kind)
    if notes:
        d["assumed"] = list(notes)
    return d


def drive_from_json(d, where: str = "drive") -> DriveSpec:
    """A checked :class:`DriveSpec` from its JSON dict (:func:`fricjax.formats.read`, kind
    ``drive``); missing fields take the defaults; a bad field is a one-line error naming it."""
    if not isinstance(d, dict):
        raise DataError(message(where, "a JSON object", type(d).__name__, "see docs/formats.md"))
    d = formats.read("drive", d, what=where)
    base = DriveSpec()
    vals = {k: float(d.get(k, getattr(base, k))) for k in DriveSpec._fields[1:-1]}
    spec = DriveSpec(kind=d.get("kind", base.kind), compliant=d.get("compliant", False), **vals)
    validate(spec, where)
    return spec


def validate(spec: DriveSpec, where: str = "drive") -> None:
    """One-line :class:`fricjax.errors.ParameterError` for a field no drive has."""
    checks = (
        ("effort_limit", spec.effort_limit > 0, "a limit > 0 (inf: none)"),
        ("dt", 0 < spec.dt <= 1.0 and math.isfinite(spec.dt), "a period in (0, 1] s"),
        ("delay", spec.delay in (0.0, 1.0), "0 or 1 sample"),
        ("encoder_step", spec.encoder_step >= 0, "a quantum >= 0 (0: perfect)"),
        ("velocity_cutoff", spec.velocity_cutoff > 0, "a cut-off > 0 Hz (inf: none)"),
        ("effort_noise", 0 <= spec.effort_noise < math.inf, "an RMS >= 0"),
        ("current_lag", 0 <= spec.current_lag < math.inf, "a time constant >= 0 s"),
    )
    for name, ok, expected in checks:
        if not ok:
            raise ParameterError(
                message(f"{where}.{name}", expected, getattr(spec, name), "fix drive.json")
            )


def load_drive(path) -> DriveSpec:
    """Read ``drive.json`` (or a params file's ``"drive"`` block) from ``path``."""
    d = formats.read_json(path, "--drive")
    if isinstance(d, dict) and isinstance(d.get("drive"), dict):
        d = d["drive"]
    return drive_from_json(d, "--drive")


def drive_from_log(
    t, q, tau, kind: str = "revolute", *, margin: float = 1.5, compliance=None, resonance=None
):
    """``(DriveSpec, notes)``: what the log shows of its drive, and what was assumed.

    * ``dt``: the median step of the time stamps [s];
    * ``encoder_step``: the position quantum, the smallest step between distinct positions if
      (95 % of) the steps are integer multiples of it; else 0 (a perfect encoder, noted);
    * ``effort_limit``: ``margin`` times the largest ``|tau|`` seen (noted: the drive's real
      limit may be larger);
    * ``delay`` 1 sample (a digital drive), velocity filter 200 Hz, no noise, no lag, rigid:
      assumed, each noted. The drive stays rigid (no stiffness or link inertia is identified)
      also where a compliance was found (``compliance``: identify's ``inertia_fit.compliance``,
      its ``resonance_above_hz`` the lower bound of the first resonance [Hz]) or given
      (``resonance`` [Hz], ``--resonance``): the note then says so instead of "none visible".
    """
    t, q, tau = (np.asarray(x, float) for x in (t, q, tau))
    notes = []
    dt = float(f"{float(np.median(np.diff(t))):.4g}")  # 1 kHz logs: 0.001, not 0.00099999
    step = 0.0
    dq = np.abs(np.diff(np.unique(q)))
    dq = dq[dq > 1e-12 * max(1.0, float(np.max(np.abs(q))))]
    if dq.size:
        s = float(np.percentile(dq, 1))
        ratio = np.abs(np.diff(q)) / s
        on = np.abs(ratio - np.round(ratio)) < 0.1
        if np.mean(on) > 0.95:
            step = s
        else:
            notes.append("no position quantum seen: assumed a perfect encoder (encoder_step 0)")
    peak = float(np.max(np.abs(tau)))
    u = units(kind)
    spec = DriveSpec(
        kind=kind,
        effort_limit=margin * peak,
        dt=dt,
        delay=1.0,
        encoder_step=step,
        velocity_cutoff=200.0,
    )
    notes.append(
        f"effort_limit {spec.effort_limit:.4g} {u['effort']} = {margin:g} x the largest |tau| "
        f"seen ({peak:.4g} {u['effort']}); state the drive's own limit with --drive"
    )
    if resonance:
        rigid = (
            f"a rigid drive model although the joint has a {resonance:.4g} Hz resonance "
            "(as given; its stiffness and link inertia are not identified)"
        )
    elif compliance:
        bound = compliance.get("resonance_above_hz", compliance.get("cap_hz"))
        rigid = (
            "a rigid drive model although the log shows a compliance (J drifts with the "
            f"filter cutoff: the first resonance lies above about {bound:.3g} Hz; its "
            "stiffness and link inertia are not identified)"
        )
    else:
        rigid = "a rigid joint (none is visible in the log)"
    notes.append(
        "assumed: a one-sample delay, a 200 Hz velocity filter, no effort noise, no current "
        f"lag, {rigid}; override with --drive DRIVE.json"
    )
    return spec, notes


def reference_from_samples(t, q, dt: float, *, duration=None, smooth_hz: float = 20.0):
    """A :class:`fricjax.reference.Reference` on the grid ``dt`` [s] from sampled positions
    ``q(t)`` (``t`` (n,) [s], ``q`` (n,) [rad or m])
    (interpolated; velocity and acceleration by differences of the position low-passed at
    ``smooth_hz`` forward and backward, so that a stepwise logged reference gives bounded
    derivatives); cut to ``duration`` s if given. Starts at ``t = 0``."""
    from scipy.signal import butter, filtfilt

    t = np.asarray(t, float) - float(t[0])
    q = np.asarray(q, float)
    T = t[-1] if duration is None else min(float(duration), t[-1])
    n = int(math.floor(T / dt + 1e-9)) + 1
    tt = np.arange(n) * dt
    qq = np.interp(tt, t, q)
    if n > 30 and smooth_hz < 0.5 / dt:
        b, a = butter(2, smooth_hz * 2 * dt)
        qq = filtfilt(b, a, qq, padlen=min(3 * max(len(a), len(b)), n - 1))
    qd = np.gradient(qq, dt)
    qdd = np.gradient(qd, dt)
    return Reference(tt, qq, qd, qdd)


def read_reference_csv(path, dt: float, *, duration=None):
    """The reference of a CSV with columns ``t`` [s], ``q_ref`` [rad or m][, ``qd_ref``,
    ``qdd_ref``] (header row; read by :func:`fricjax.io.read_csv`, the log reader) on the grid
    ``dt`` [s]; missing derivatives are computed as in :func:`reference_from_samples`."""

    cols = read_csv(path, "t,q_ref[,qd_ref,qdd_ref]", "")
    for c in ("t", "q_ref"):
        if c not in cols:
            raise DataError(
                message(
                    "--reference",
                    "columns t, q_ref[, qd_ref, qdd_ref]",
                    list(cols),
                    f"add a column {c!r}",
                )
            )
    for c, v in cols.items():
        if isinstance(v, NonNumeric) and c in ("t", "q_ref", "qd_ref", "qdd_ref"):
            raise DataError(
                message(f"--reference: {c}", "numbers", v.value, f"fix data row {v.row + 1}")
            )
    t, q = cols["t"], cols["q_ref"]
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(q)) and np.all(np.diff(t) > 0)):
        raise DataError(
            message(
                "--reference",
                "finite values with increasing t",
                "NaN or unsorted t",
                "fix the file",
            )
        )
    if "qd_ref" not in cols:
        return reference_from_samples(t, q, dt, duration=duration)
    t0 = t - t[0]
    T = t0[-1] if duration is None else min(float(duration), t0[-1])
    tt = np.arange(int(math.floor(T / dt + 1e-9)) + 1) * dt
    qd = np.interp(tt, t0, cols["qd_ref"])
    qdd = np.interp(tt, t0, cols["qdd_ref"]) if "qdd_ref" in cols else np.gradient(qd, dt)
    return Reference(tt, np.interp(tt, t0, q), qd, qdd)


def reference_from_params(params: dict, dt: float, *, duration=None):
    """The reference stored by ``fricjax identify`` in a params dict (``"reference"``:
    ``{"dt" [s], "q" (n,) [rad or m]}``) on the grid ``dt`` [s], cut to ``duration`` [s]; None
    if there is none."""
    r = params.get("reference") if isinstance(params, dict) else None
    if not isinstance(r, dict) or "q" not in r:
        return None
    q = np.asarray(r["q"], float)
    t = np.arange(len(q)) * float(r.get("dt", dt))
    return reference_from_samples(t, q, dt, duration=duration)


def scaled_paper_reference(motion: dict, dt: float, *, duration=None):
    """The paper reference scaled to the travel and speed a log covers: amplitude half the
    travel ``(q_max - q_min) / 2`` [rad or m] about its middle, frequency ``f = speed / (2 pi
    A)`` [Hz] so that its peak speed is the log's ``speed`` (99th percentile of ``|qd|``)
    [rad/s or m/s]; ``duration`` [s] default 10. ``motion``: ``{"q_min", "q_max", "speed"}``."""

    A = 0.5 * (float(motion["q_max"]) - float(motion["q_min"]))
    mid = 0.5 * (float(motion["q_max"]) + float(motion["q_min"]))
    v = float(motion["speed"])
    if not (A > 0 and v > 0):
        return None
    f = v / (2 * math.pi * A)
    r = paper_reference(dt, f=f, duration=10.0 if duration is None else float(duration))
    return Reference(r.t, mid + A * r.q, A * r.qd, A * r.qdd)


def motion_of(q, dt: float) -> dict:
    """``{"q_min", "q_max", "speed"}`` of logged positions ``q`` (n,) [rad or m] sampled at
    ``dt`` [s] (``speed``: the 99th percentile of ``|dq/dt|``)."""
    q = np.asarray(q, float)
    return {
        "q_min": float(np.min(q)),
        "q_max": float(np.max(q)),
        "speed": float(np.percentile(np.abs(np.gradient(q, dt)), 99)),
    }


__all__ = [
    "scaled_paper_reference",
    "motion_of",
    "DriveSpec",
    "FORMAT",
    "units",
    "to_drive",
    "apply_drive",
    "drive_to_json",
    "drive_from_json",
    "load_drive",
    "drive_from_log",
    "reference_from_samples",
    "read_reference_csv",
    "reference_from_params",
]
