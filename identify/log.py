"""Loading joint logs: CSV (header row), NPZ or a pandas DataFrame.

A log has the columns ``t`` [s], ``q`` (position), ``tau`` (effort) and optionally ``qd``
(velocity). Units are what the user declares: ``position_unit`` is ``"rad"`` (default), ``"deg"``
(converted to rad) or ``"m"`` (a prismatic drive, kept in m); ``effort_unit`` is ``"Nm"`` (default)
or ``"N"``. Inside fricjax everything is SI: rad, rad/s, N m for a revolute joint, m, m/s, N for a
prismatic one.

Every problem with the data raises :class:`fricjax.errors.DataError` with a one-line message that
names the row (1-based data row, the header not counted) or the column and says how to fix it.
Nothing is silently dropped: with ``drop_bad_rows=True`` rows with NaN/inf, duplicated or
backwards timestamps are removed and their count is reported in ``Log.info["dropped_rows"]``.

Values beyond :data:`ABSURD` in magnitude (``1e300``), or beyond :data:`OUTLIER` times the
column's 99th percentile of magnitude, are bad rows like NaN/inf: refused, or dropped with
``drop_bad_rows=True``.

A time gap (a step longer than :data:`GAP_FACTOR` median periods, e.g. where the logger paused
or where dropped rows were) is never filled with invented samples: ``gaps="refuse"`` (default)
refuses the log naming the gap; ``gaps="longest"`` keeps the longest gap-free part and reports
every segment in ``Log.info["segments"]`` and ``Log.info["notes"]``. Only small timestamp jitter
(spacing within ``jitter_tol`` .. ``GAP_FACTOR`` of the median) is resampled onto a uniform grid
at the median period by linear interpolation, said so in ``Log.info["resampled"]`` and
``Log.info["notes"]``. ``Log.info["samples"]`` counts the real rows used, never grid points.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import NamedTuple

import numpy as np

from fricjax import io as _io
from fricjax.errors import DataError, FricjaxTypeError, message
from fricjax.io import NonNumeric, frame_columns, read_csv

POSITION_UNITS = {"rad": 1.0, "deg": np.pi / 180.0, "m": 1.0}
EFFORT_UNITS = ("Nm", "N")
MIN_ROWS = 50
#: A step between timestamps longer than this many median periods is a gap.
GAP_FACTOR = 1.75
#: No log value in SI units (s, rad, m, N m, N) comes near this magnitude.
ABSURD = 1e12
#: A value this many times beyond the column's 99th percentile of magnitude is a corrupt row.
OUTLIER = 1e6
GAP_POLICIES = ("refuse", "longest")
#: The fields ``--columns`` maps to the log's own column names (``q_ref``: the reference
#: ``identify`` stores, docs/your_joint.md).
FIELDS = ("t", "q", "tau", "qd", "q_ref")
#: A median sampling period above this [s] is not a joint log in seconds (e.g. milliseconds).
MAX_PERIOD = 0.1
#: Whole-number positions spanning at least this many steps of 1 are encoder counts.
COUNTS_SPAN = 100
#: A prismatic axis that travels farther [m] or faster [m/s] is not logged in metres.
PRISMATIC_SPAN, PRISMATIC_SPEED = 100.0, 50.0


class Log(NamedTuple):
    """A validated joint log on a uniform time grid, in SI units.

    ``t, q, tau`` and (if logged) ``qd`` are float64 arrays of shape ``(n,)``; ``dt`` the sampling
    period [s]; ``kind`` ``"revolute"`` (rad, N m) or ``"prismatic"`` (m, N); ``info`` a dict with
    the source (file, rows read, rows used, dropped rows, sampling, resampling, units, notes).
    """

    t: np.ndarray  # (n,) time [s]
    q: np.ndarray  # (n,) position [rad] or [m]
    tau: np.ndarray  # (n,) effort [N m] or [N]
    qd: np.ndarray | None  # (n,) logged velocity [rad/s] or [m/s], or None
    dt: float  # sampling period [s]
    kind: str  # "revolute" | "prismatic"
    info: dict

    @property
    def units(self) -> dict:
        """SI units of the columns (``{"q": "rad", "qd": "rad/s", "tau": "N m", ...}``)."""
        return units_for(self.kind)


def units_for(kind: str) -> dict:
    """The SI unit names used for a ``"revolute"`` or ``"prismatic"`` joint."""
    if kind == "prismatic":
        return {
            "t": "s",
            "q": "m",
            "qd": "m/s",
            "qdd": "m/s^2",
            "tau": "N",
            "inertia": "kg",
            "sigma0": "N/m",
            "viscous": "N s/m",
            "level": "N",
        }
    return {
        "t": "s",
        "q": "rad",
        "qd": "rad/s",
        "qdd": "rad/s^2",
        "tau": "N m",
        "inertia": "kg m^2",
        "sigma0": "N m/rad",
        "viscous": "N m s/rad",
        "level": "N m",
    }


def _parse_columns(columns) -> dict:
    """``{"t": "time", ...}`` from a dict or a ``"t=time,q=pos"`` string (log name per field)."""
    if columns is None:
        return {}
    out = {}
    if isinstance(columns, dict):
        columns = ",".join(f"{k}={v}" for k, v in columns.items())
    for part in str(columns).split(","):
        part = part.strip()
        if not part:
            continue
        if "=" not in part:
            raise DataError(
                message(
                    "--columns",
                    "FIELD=NAME pairs such as t=time,q=pos",
                    part,
                    "write each mapping as field=column_name",
                )
            )
        k, v = part.split("=", 1)
        out[k.strip()] = v.strip()
    unknown = sorted(set(out) - set(FIELDS))
    if unknown:
        raise DataError(
            message(
                "--columns",
                f"fields among {', '.join(FIELDS)}",
                unknown[0],
                "map only those fields, e.g. t=time,q=pos,tau=torque",
            )
        )
    return out


def _read_npz(path: Path) -> dict:
    """The 1-D real arrays of an ``.npz`` (a zip of ``.npy``); anything else is one line."""

    with open(path, "rb") as f:
        magic = f.read(4)
    if magic != b"PK\x03\x04":
        what = "a single .npy array" if magic[:1] == b"\x93" else "not a zip archive"
        raise DataError(
            f"{path}: not an NPZ file ({what}); pass an .npz written by numpy.savez with "
            "arrays t, q, tau [, qd], or name a CSV log .csv"
        )
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except Exception as e:
        text = " ".join(str(e).split())[:120]
        raise DataError(
            f"{path}: cannot read as NPZ ({text}); pass an .npz with arrays t, q, tau "
            "[, qd] of equal length"
        ) from None
    out = {}
    for k, a in arrays.items():
        if a.dtype.kind not in "biuf":
            raise DataError(
                f"{path}: array {k!r} has dtype {a.dtype} (not real numbers); store real "
                "float64 values (for a complex array: its real part, if that is the data)"
            )
        if a.ndim > 1 and sorted(a.shape)[-2] > 1:
            raise DataError(
                f"{path}: array {k!r} has shape {a.shape}; store one 1-D array per column "
                "(t, q, tau [, qd]) of equal length"
            )
        if a.size > _io.MAX_ROWS:  # read now: the limit may be set at run time
            raise DataError(
                f"{path}: array {k!r} has {a.size} samples, more than the {_io.MAX_ROWS} a log "
                "may have (docs/formats.md); cut it to the part with motion or decimate it"
            )
        out[k] = np.asarray(a, dtype=float).reshape(-1)
    return out


def load_log(
    source,
    *,
    position_unit: str = "rad",
    effort_unit: str = "Nm",
    columns=None,
    drop_bad_rows: bool = False,
    jitter_tol: float = 0.01,
    check_units: bool = True,
    min_rows: int = MIN_ROWS,
    gaps: str = "refuse",
) -> Log:
    """Read and validate a joint log.

    ``source``: a path to a ``.csv`` (header row) or ``.npz`` file, a pandas ``DataFrame``, or a
    dict of arrays. ``columns`` maps the fields ``t, q, tau, qd`` to the log's own column names
    (dict or ``"t=time,q=pos,tau=torque"``). ``position_unit``: ``rad`` | ``deg`` | ``m``;
    ``effort_unit``: ``Nm`` | ``N``. ``check_units``: refuse a revolute log whose position looks
    like degrees when radians were declared. ``gaps``: ``"refuse"`` a log with a time gap, or
    keep its ``"longest"`` gap-free part. Returns a :class:`Log` in SI units on a uniform grid.
    """
    kind = _kind_of_units(position_unit, effort_unit, gaps)
    mapping = _parse_columns(columns)
    data, name, names = _read_columns(source, mapping)
    n_read = len(data["t"])
    data, rows, notes, dropped = _drop_bad_rows(data, name, names, drop_bad_rows)
    data, segments = _split_gaps(data, rows, name, names["t"], gaps, min_rows, notes)
    n = len(data["t"])
    if n < min_rows:
        raise DataError(
            f"{name}: only {n} usable rows (need at least {min_rows}); log a longer "
            "experiment (several seconds of motion)"
        )
    data, t, dt, jitter, grid = _uniform_grid(data, jitter_tol, notes)
    q, qd, tau = _in_si(data, t, dt, name, names, kind, position_unit, check_units)
    u = units_for(kind)
    info = {
        "file": name,
        "rows_read": int(n_read),
        "rows_used": len(rows),
        "dropped_rows": int(n_read - len(rows)),
        "dropped": dropped,
        "samples": int(n),
        "grid_points": int(grid),
        "segments": segments,
        "dt": dt,
        "rate_hz": 1.0 / dt,
        "duration": float(t[-1] - t[0]),
        "timestamp_jitter": jitter,
        "resampled": jitter > jitter_tol,
        "columns": names,
        "declared_units": {"position": position_unit, "effort": effort_unit},
        "units": u,
        "notes": notes,
    }
    return Log(t=t, q=q, tau=tau, qd=qd, dt=dt, kind=kind, info=info)


def _kind_of_units(position_unit: str, effort_unit: str, gaps: str) -> str:
    """``"revolute"`` or ``"prismatic"`` from the declared units, each checked (one line)."""
    if gaps not in GAP_POLICIES:
        raise DataError(message("--gaps", "'refuse' or 'longest'", gaps, "pass --gaps refuse"))
    if position_unit not in POSITION_UNITS:
        raise DataError(
            message(
                "--position-unit",
                "one of rad, deg, m",
                position_unit,
                "pass rad or deg for a revolute joint, m for a prismatic one",
            )
        )
    if effort_unit not in EFFORT_UNITS:
        raise DataError(
            message(
                "--effort-unit", "one of Nm, N", effort_unit, "pass Nm for a torque, N for a force"
            )
        )
    kind = "prismatic" if position_unit == "m" else "revolute"
    if kind == "prismatic" and effort_unit != "N":
        raise DataError(
            message(
                "--effort-unit",
                "N for a prismatic drive (--position-unit m)",
                effort_unit,
                "pass --effort-unit N (a force in newtons)",
            )
        )
    if kind == "revolute" and effort_unit != "Nm":
        raise DataError(
            message(
                "--effort-unit",
                "Nm for a revolute joint",
                effort_unit,
                "pass --effort-unit Nm, or --position-unit m for a linear axis",
            )
        )
    return kind


def _read_columns(source, mapping):
    """``(data, name, names)``: the fields ``t, q, tau`` (and ``qd`` if logged) as float64
    ``(n,)`` from a path, a dict or a DataFrame; ``name`` the source in messages, ``names``
    field -> the log's column."""
    if isinstance(source, (str, os.PathLike)):
        path = Path(source)
        name = str(path)
        if not path.exists():
            raise DataError(f"{path}: no such file; pass the path of a .csv or .npz log")
        if path.is_dir():
            raise DataError(f"{path}: a folder, not a log; pass the path of a .csv or .npz file")
        if path.suffix.lower() == ".npz":
            raw = _read_npz(path)
        else:
            wanted = [mapping.get(f, f) for f in ("t", "q", "tau", "qd")]
            raw = read_csv(path, usecols=wanted)
    elif isinstance(source, dict):
        name = "<dict>"
        raw = {k: _real_column(v, k) for k, v in source.items()}
    elif hasattr(source, "columns") and hasattr(source, "to_numpy"):
        name = "<DataFrame>"
        raw = frame_columns(source, name)
    else:
        raise FricjaxTypeError(
            message(
                "log",
                "a path, a pandas DataFrame or a dict of arrays",
                type(source).__name__,
                "pass one of those",
            )
        )

    data = {}
    for field in ("t", "q", "tau", "qd"):
        col = mapping.get(field, field)
        if col not in raw:
            if field == "qd" and "qd" not in mapping:
                continue
            have = ", ".join(map(str, getattr(raw, "header", raw))) or "none"
            raise DataError(
                f"{name}: missing column {col!r} (field {field}); the log has "
                f"columns: {have}; rename it or map it with --columns {field}=NAME"
            )
        v = raw[col]
        if isinstance(v, NonNumeric):
            raise DataError(
                f"{name}: row {v.row + 1}, column {col!r}: {v.value!r} is not a "
                "number; fix or remove that row (or pass --drop-bad-rows if it is "
                "empty)"
            )
        data[field] = np.asarray(v, dtype=float).reshape(-1)
    n_read = len(data["t"])
    for k, v in data.items():
        if len(v) != n_read:
            raise DataError(
                f"{name}: column {mapping.get(k, k)!r} has {len(v)} values but "
                f"column 't' has {n_read}; pass columns of equal length"
            )
    names = {k: mapping.get(k, k) for k in data}

    return data, name, names


def _drop_bad_rows(data, name, names, drop_bad_rows: bool):
    """``(data, rows, notes, dropped)``: the rows without NaN/inf/absurd values and with
    strictly increasing time (refused in one line unless ``drop_bad_rows``), ``rows`` the
    0-based data row of each kept sample, ``dropped`` the counts per reason."""
    n_read = len(data["t"])
    notes: list[str] = []
    keep = np.ones(n_read, bool)
    bad = np.zeros(n_read, bool)
    for k, v in data.items():
        bad |= _corrupt(v, k)
    dropped = {"non_finite": 0, "duplicate_time": 0, "backwards_time": 0}
    if bad.any():
        if not drop_bad_rows:
            i = int(np.argmax(bad))
            col = next(names[k] for k, v in data.items() if _corrupt(v, k)[i])
            raise DataError(
                f"{name}: row {i + 1}, column {col!r} is {data_val(data, names, i, col)}"
                f" ({int(bad.sum())} such rows: NaN, inf, or beyond {ABSURD:g} or "
                f"{OUTLIER:g} times the column's typical magnitude); fix the log or pass "
                "--drop-bad-rows to remove them (the count is reported)"
            )
        dropped["non_finite"] = int(bad.sum())
        keep &= ~bad
    t = data["t"]
    # timestamps: strictly increasing among the kept rows
    idx = np.flatnonzero(keep)
    if len(idx) >= 2:
        dtt = np.diff(t[idx])
        dup = np.flatnonzero(dtt == 0)
        back = np.flatnonzero(dtt < 0)
        if (len(dup) or len(back)) and not drop_bad_rows:
            if len(dup):
                i = int(idx[dup[0] + 1])
                raise DataError(
                    f"{name}: row {i + 1}, column {names['t']!r}: timestamp "
                    f"{float(t[i])!r} repeats row {int(idx[dup[0]]) + 1} ({len(dup)} "
                    "duplicates); remove the repeated rows or pass --drop-bad-rows"
                )
            i = int(idx[back[0] + 1])
            raise DataError(
                f"{name}: row {i + 1}, column {names['t']!r}: timestamp {float(t[i])!r} is "
                f"before the previous one {float(t[idx[back[0]]])!r} (time must increase); "
                "sort the log by time or pass --drop-bad-rows"
            )
        if len(dup) or len(back):
            # keep a row only if its time is after the last kept time (running maximum)
            tk = t[idx]
            runmax = np.maximum.accumulate(tk)
            ok = np.ones(len(idx), bool)
            ok[1:] = tk[1:] > runmax[:-1]
            dropped["duplicate_time"] = int(np.sum(np.diff(tk) == 0))
            dropped["backwards_time"] = int((~ok).sum()) - dropped["duplicate_time"]
            keep[idx[~ok]] = False
    n_drop = int(n_read - keep.sum())
    if n_drop:
        notes.append(
            f"dropped {n_drop} bad rows ({dropped['non_finite']} with NaN/inf, "
            f"{dropped['duplicate_time']} duplicated and "
            f"{dropped['backwards_time']} backwards timestamps)"
        )
    data = {k: v[keep] for k, v in data.items()}
    return data, np.flatnonzero(keep), notes, dropped


def _uniform_grid(data, jitter_tol: float, notes: list):
    """``(data, t, dt, jitter, grid points)``: a log whose timestamps jitter by more than
    ``jitter_tol`` of the median step resampled onto a uniform grid (linear interpolation,
    noted)."""
    t, n = data["t"], len(data["t"])
    steps = np.diff(t)
    dt = float(np.median(steps))
    jitter = float(np.max(np.abs(steps - dt)) / dt)
    grid = n
    if jitter > jitter_tol:
        m = int(np.floor((t[-1] - t[0]) / dt + 1e-9)) + 1
        grid = m
        tg = t[0] + dt * np.arange(m)
        for k in list(data):
            data[k] = np.interp(tg, t, data[k])
        gap = float(steps.max())
        notes.append(
            f"irregular sampling (spacing {steps.min():.6g}..{gap:.6g} s, median "
            f"{dt:.6g} s): resampled by linear interpolation onto a uniform "
            f"{dt:.6g} s grid ({m} grid points from {n} rows)"
        )
        t = tg

    return data, t, dt, jitter, grid


def _in_si(data, t, dt, name, names, kind, position_unit, check_units):
    """``(q, qd or None, tau)`` in SI units, the time and position units checked (a log that
    looks like degrees or milliseconds is refused) and a log without motion refused."""
    if check_units:
        _check_time_unit(name, names["t"], dt)
        _check_position_unit(name, names["q"], data["q"], t, kind)
    scale = POSITION_UNITS[position_unit]
    q = data["q"] * scale
    qd = data["qd"] * scale if "qd" in data else None
    tau = data["tau"]

    span = float(np.ptp(q))
    steps_q = np.abs(np.diff(q))
    res = float(np.min(steps_q[steps_q > 0])) if np.any(steps_q > 0) else 0.0
    if span == 0.0 or (res > 0 and span < 5 * res):
        raise DataError(
            f"{name}: column {names['q']!r} shows no motion (range {span:.3g}); log "
            "an experiment in which the joint moves"
        )
    if check_units and kind == "revolute" and position_unit == "rad":
        vmax = float(np.percentile(np.abs(np.diff(q)) / np.diff(t), 99.5))
        if span > 2 * 360.0 or (span > 90.0 and vmax > 50.0):
            raise DataError(
                f"{name}: column {names['q']!r} spans {span:.4g} with speeds up to "
                f"{vmax:.3g} per s, which looks like degrees, not radians; pass "
                "--position-unit deg (or --no-unit-check if these are radians)"
            )

    return q, qd, tau


def _real_column(v, name) -> np.ndarray:
    """A dict log's column as float64 ``(n,)``; complex or 2-D data is one line."""
    a = np.asarray(v)
    if a.dtype.kind == "c":
        raise DataError(
            f"<dict>: column {name!r} is complex; pass real float64 values (its real part, "
            "if that is the data)"
        )
    if a.ndim > 1 and sorted(a.shape)[-2] > 1:
        raise DataError(f"<dict>: column {name!r} has shape {a.shape}; pass 1-D arrays")
    try:
        return np.asarray(a, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise DataError(f"<dict>: column {name!r} is not numbers; pass float arrays") from None


def check_effort(log: Log) -> None:
    """Refuse a log whose effort column is all zero or constant (nothing to identify from):
    one :class:`DataError` line naming the column. ``load_log`` accepts such a log (a
    position-only log has uses); :func:`fricjax.identify.identify` calls this first."""
    tau = np.asarray(log.tau, float)
    if np.ptp(tau) <= 1e-12 * max(float(np.max(np.abs(tau))), 1e-300):
        what = "all zero" if not np.any(tau) else f"constant ({float(tau[0]):.6g})"
        col = (log.info.get("columns") or {}).get("tau", "tau")
        raise DataError(
            f"{log.info.get('file', 'log')}: effort column {col!r} is {what}: no effort to "
            "identify from; log the commanded torque (or current times the torque constant) "
            "in it, or map the right column with --columns tau=NAME"
        )


def data_val(data, names, i, col):
    """The value of log column ``col`` at row ``i`` as text (for error messages)."""
    for k, nm in names.items():
        if nm == col:
            return repr(float(data[k][i]))
    return "?"


def _check_time_unit(name, tcol, dt) -> None:
    """Refuse a median sampling period beyond :data:`MAX_PERIOD` s (time not in seconds)."""
    if dt > MAX_PERIOD:
        raise DataError(
            f"{name}: column {tcol!r} steps by {dt:.6g} per sample (median), {1 / dt:.3g} "
            "samples per s if that is seconds; time looks like milliseconds (or another "
            "unit): pass t in seconds (milliseconds / 1000), or --no-unit-check if the log "
            "really is sampled this slowly"
        )


def _check_position_unit(name, qcol, q, t, kind) -> None:
    """Refuse a position in encoder counts (whole numbers spanning :data:`COUNTS_SPAN` or more
    in steps of 1), and a prismatic position beyond :data:`PRISMATIC_SPAN` m or
    :data:`PRISMATIC_SPEED` m/s."""
    span = float(np.ptp(q)) if q.size else 0.0
    steps = np.abs(np.diff(q))
    step = float(np.min(steps[steps > 0])) if np.any(steps > 0) else 0.0
    if span >= COUNTS_SPAN and step >= 1.0 and np.all(q == np.round(q)):
        raise DataError(
            f"{name}: column {qcol!r} holds whole numbers spanning {span:.6g} in steps of "
            f"{step:.6g}, which look like encoder counts; convert them to rad (counts * 2 pi "
            "/ counts per revolution) or m (counts * metres per count), or pass "
            "--no-unit-check"
        )
    if kind == "prismatic" and len(q) > 1:
        speed = float(np.percentile(steps / np.diff(t), 99.5))
        if span > PRISMATIC_SPAN or speed > PRISMATIC_SPEED:
            raise DataError(
                f"{name}: column {qcol!r} spans {span:.4g} with speeds up to {speed:.3g} per "
                f"s, which is not metres (limits {PRISMATIC_SPAN:g} m, "
                f"{PRISMATIC_SPEED:g} m/s); convert mm / 1000 or counts to m, or pass "
                "--no-unit-check"
            )


def _corrupt(v: np.ndarray, field: str) -> np.ndarray:
    """Rows of column ``v`` that no sensor gives: NaN/inf, beyond :data:`ABSURD` (time: its
    square, epoch seconds being legal) or :data:`OUTLIER` times the 99th percentile of |v|."""
    bad = ~np.isfinite(v)
    a = np.abs(np.where(bad, 0.0, v))
    bad |= a > (ABSURD**1.25 if field == "t" else ABSURD)
    if field != "t" and a.size:
        typical = float(np.percentile(a[~bad], 99)) if np.any(~bad) else 0.0
        if typical > 0:
            bad |= a > OUTLIER * typical
    return bad


def _split_gaps(data, rows, name, tcol, gaps, min_rows, notes):
    """Cut ``data`` at the time gaps; refuse them, or keep the longest gap-free part.

    Returns ``(data, segments)``, ``segments`` a list of ``{"rows": [first, last] (1-based),
    "t0", "t1", "samples"}`` of every gap-free part (one when there is no gap).
    """
    t = data["t"]
    if len(t) < 3:
        return data, []
    steps = np.diff(t)
    dt = float(np.median(steps))
    cut = np.flatnonzero(steps > GAP_FACTOR * dt)
    bounds = np.concatenate([[0], cut + 1, [len(t)]])
    segs = [
        {
            "rows": [int(rows[a]) + 1, int(rows[b - 1]) + 1],
            "t0": float(t[a]),
            "t1": float(t[b - 1]),
            "samples": int(b - a),
        }
        for a, b in zip(bounds[:-1], bounds[1:])
    ]
    if not len(cut):
        return data, segs
    k = int(np.argmax([s["samples"] for s in segs]))
    i = int(cut[0])
    first = (
        f"{name}: column {tcol!r} jumps by {float(steps[i]):.6g} s "
        f"({float(steps[i]) / dt:.4g} sampling periods of {dt:.6g} s) from row "
        f"{int(rows[i]) + 1} to row {int(rows[i + 1]) + 1} ({len(cut)} such gaps, "
        f"{len(segs)} gap-free parts)"
    )
    if gaps == "refuse":
        best = segs[k]
        raise DataError(
            f"{first}; a gap is never filled with invented samples: log without pauses, cut "
            f"the log at the gaps, or pass --gaps longest to use the longest part (rows "
            f"{best['rows'][0]}..{best['rows'][1]}, {best['samples']} samples, "
            f"{best['t0']:.6g}..{best['t1']:.6g} s)"
        )
    a, b = int(bounds[k]), int(bounds[k + 1])
    notes.append(
        f"{first}; kept the longest gap-free part, rows {segs[k]['rows'][0]}.."
        f"{segs[k]['rows'][1]} ({segs[k]['samples']} samples, {segs[k]['t0']:.6g}.."
        f"{segs[k]['t1']:.6g} s); the other parts are listed in source.segments"
    )
    for j, s in enumerate(segs):
        s["used"] = j == k
    return {key: v[a:b] for key, v in data.items()}, segs
