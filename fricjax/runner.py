"""Run a fricjax controller from a loop outside JAX: a real-time loop, another simulator, a pipe.

* :class:`Runner` holds the controller state; ``runner.step(t, q, qd, q_ref, qd_ref, qdd_ref)``
  takes Python/numpy floats (the measured position and velocity, the reference) and returns the
  commanded effort as a Python float. Inside is the controller's own ``step``, jitted once with
  the gains compiled in, so it computes what :func:`fricjax.simulate.simulate` computes, bit for
  bit. The state is initialized on the first observation (what ``simulate`` does: its
  :func:`fricjax.drive.first_observation` equals its period-0 observation), or by
  :meth:`Runner.reset`. Overhead per call: measured in ``benchmarks/bench_runner.py``.
* :func:`load_gains` builds the gains from a file without a fricjax ``Joint``: a tuned file
  (``fricjax tune``), a controller file (``fricjax synthesize``), the tuned-gains preset
  (``fricjax/data/tuned_gains.json``), a bare gains block, or a params file (``fricjax
  identify``), from which it builds the presets of the fair comparison.
* :class:`SimulatedDrive` is the drive and sensor stage of :mod:`fricjax.drive` for a loop that
  drives another simulator's mechanics (numpy in and out).
* ``fricjax replay CONTROLLER_OR_TUNED.json`` (:mod:`fricjax.app.replay_cli`) runs a
  :class:`Runner` over stdin/stdout.

Units follow the joint (rad, rad/s, N m; m, m/s, N for a prismatic axis).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from fricjax import drive as dr
from fricjax import formats
from fricjax.controllers import registry
from fricjax.controllers.fuzzy_observer import fuzzy_from_dict
from fricjax.controllers.load_ff import params_load
from fricjax.controllers.serialize import controller_for, gains_from_dict
from fricjax.controllers.validation import validate_gains
from fricjax.design.sampled_certificate import require_certificate
from fricjax.drive import effort_noise
from fricjax.errors import DataError, ParameterError, message
from fricjax.export_c import CRunner
from fricjax.simulate import Controller, Observation

#: Which controllers a file can provide, by name: the registry's kinds with a preset (live).
NAMES = registry.Names("preset")
#: How messages name the file :func:`load_gains` reads (the ``replay``/``export-c`` argument).
FILE = "CONTROLLER_OR_TUNED.json"
#: The kinds of file (:mod:`fricjax.formats`) :func:`load_gains` reads besides ``params``.
FILE_KINDS = ("tuned", "controller", "tuned_gains", "gains")


# --------------------------------------------------------------------------------------------
# Gains from a file


def _fuzzy_of_params(f: dict):
    """The params file's ``fuzzy`` block as the gains' form (membership as a dict)."""
    m = f.get("membership", "triangular")
    if isinstance(m, str):
        m = {"type": m, **({"width": f["width"]} if "width" in f else {})}
    return {**{k: f[k] for k in ("nodes", "alpha", "sigma0", "d0") if k in f}, "membership": m}


def presets_from_params(params: dict, *, delay: float = 1.0, dt: float = 1e-3) -> dict:
    """The fair comparison's starting gains on an identified joint, without a ``Joint``:
    ``{kind name -> gains}``, each registered kind's preset
    (:mod:`fricjax.controllers.registry`) on the params' nominal model. Every preset has the
    acceleration feed-forward of the identified inertia; PD: Table II's gains; DOB: Table II's
    PD with the nominal model (inertia, Stribeck ``fv``) from ``params`` and Table II's cut-off,
    ``delay`` [samples] the delay of the loop it runs in; proposed: Table II's gains on the
    params' fuzzy model (:func:`fricjax.controllers.table2_proposed`, as ``fricjax synthesize``
    starts from); fuzzy_ff: the fuzzy model as feed-forward with a 20 Hz residual DOB; each
    with the feed-forward of the params' position-dependent load where it has one. Only
    ``inertia`` and ``fuzzy`` are required (checked by the params schema's rules for them)."""

    formats.read("params", params, what="PARAMS", only=("inertia", "fuzzy"))
    st = params.get("stribeck", {})
    if not isinstance(st, dict):  # the one other field the presets use: stribeck.fv
        raise DataError(message("PARAMS.stribeck", "a JSON object", st, "re-run fricjax identify"))
    if "fv" in st:
        formats.check("nonneg", st["fv"], "PARAMS.stribeck.fv", "re-run fricjax identify")
    J = float(params["inertia"])
    if not (math.isfinite(J) and J > 0):
        raise ParameterError(
            message("PARAMS.inertia", "a positive inertia", J, "fix the identified inertia")
        )
    fv = float(st.get("fv", params["fuzzy"].get("d0", 0.0)))
    fz = fuzzy_from_dict(_fuzzy_of_params(params["fuzzy"]), "PARAMS.fuzzy")
    nominal = registry.Nominal(J, fv, fz, float(delay), float(dt), load=params_load(params))
    return {k.name: k.preset(nominal) for k in registry.kinds() if k.preset}


def load_gains(path_or_dict, controller: str | None = None, *, delay=None, dt: float = 1e-3):
    """Gains of one controller from a JSON file (or its dict), validated; no ``Joint`` needed.

    Accepted: a tuned file (``"format": "fricjax.tuned/1"``) or a controller file from ``fricjax
    synthesize`` (their ``"controller"`` block, and optional ``"pd"``/``"dob"`` blocks); the
    tuned-gains preset (``"gains": {name: block}``); a bare gains block (``"kind"``); a params
    file (``"format": "fricjax.params/1"``: :func:`presets_from_params`). ``controller`` picks
    ``"pd"``, ``"dob"`` or ``"proposed"`` where the file has several (default: the file's own
    controller, ``"proposed"`` for presets). ``delay`` [samples, 0 or 1]: overrides the
    ``delay`` of a DOB or fuzzy_ff (set it to the delay of the loop the controller runs in);
    ``dt`` [s]: the control period the DOB cut-off is checked against.
    """

    if controller is not None and controller not in NAMES:
        raise ParameterError(
            message("controller", f"one of {list(NAMES)}", controller, "pick one of them")
        )
    if isinstance(path_or_dict, dict):
        d, where = path_or_dict, "the given dict"
    else:
        d, where = formats.read_json(path_or_dict, FILE), FILE
    kind = formats.kind_of(d)
    if kind == "params":
        g = presets_from_params(d, delay=1.0 if delay is None else float(delay), dt=dt)[
            controller or "proposed"
        ]
        return g
    if kind not in FILE_KINDS:
        raise DataError(
            message(
                where,
                'a tuned, controller, tuned-gains, params file or a gains block ("kind")',
                d.get("format", sorted(d)[:8]) if isinstance(d, dict) else type(d).__name__,
                "pass the file written by fricjax tune, synthesize or identify",
            )
        )
    d = formats.read(kind, d, what=where)
    if kind in ("controller", "tuned"):
        require_certificate(d, where)
    if kind == "gains":
        blocks = {d["kind"]: d}
    elif kind == "tuned_gains":
        blocks = dict(d["gains"])
    else:
        blocks = {k: {"kind": k, **d[k]} for k in ("pd", "dob") if k in d}
        c = d.get("controller")
        if c is None:
            raise DataError(
                message(
                    f"{where}: controller",
                    "the gains of a verified synthesis",
                    None,
                    "the synthesis failed (see its status); synthesize again",
                )
            )
        blocks[c["kind"]] = c
    if controller is None:
        controller = "proposed" if "proposed" in blocks else next(iter(blocks))
    if controller not in blocks:
        raise DataError(
            message(
                "controller",
                f"one of the file's controllers {sorted(blocks)}",
                controller,
                "pick one the file has",
            )
        )
    g = gains_from_dict(blocks[controller], dt=dt)
    if delay is not None and "delay" in g._fields:  # a DOB's, fuzzy_ff's residual DOB's
        g = g._replace(delay=float(delay))
    return g


# --------------------------------------------------------------------------------------------
# The runner

#: Where :class:`Runner` runs the step: the jitted JAX step, or the exported C step (ctypes).
BACKENDS = ("jax", "c")
#: Order of the observation fields in a row (and in :meth:`Runner.step_row`).
ROW = ("t", "dt", "q", "qd", "q_ref", "qd_ref", "qdd_ref")


class Runner:
    """A controller with its state, for a loop outside JAX (numpy/Python floats in and out).

    ``Runner(gains, controller=None, dt=1e-3)``: ``controller`` defaults to
    :func:`fricjax.controllers.controller_for` ``(gains, dob_order=, reading=)``. Per period call
    :meth:`step` with the measured position [rad] and velocity [rad/s] and the reference; it
    returns the commanded effort [N m] (before the drive's delay, limit and noise:
    :mod:`fricjax.drive`). The first call initializes the state on its own observation, as
    :func:`fricjax.simulate.simulate` does (or call :meth:`reset` with another one).

    ``backend="c"``: the same interface over the exported C step
    (:class:`fricjax.export_c.CRunner`, compiled once with the system C compiler, called
    through ``ctypes``; about 1 us per call against tens for the JAX step,
    benchmarks/bench_runner.py); equal to the JAX step to rounding (tests/test_export_c.py).
    The controller's state is then C's (:attr:`state` is None).
    """

    def __init__(
        self,
        gains,
        controller=None,
        *,
        dt: float = 1e-3,
        dob_order=2,
        reading="consistent",
        backend: str = "jax",
    ):

        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise ParameterError(
                message("dt", "a positive control period in s", dt, "pass e.g. 1e-3")
            )
        if backend not in BACKENDS:
            raise ParameterError(message("backend", " or ".join(BACKENDS), backend, "pass 'c'"))
        validate_gains(gains, dt=dt)
        self._c = None
        if backend == "c":
            if controller is not None:
                raise ParameterError(
                    message("controller", "None with backend='c'", controller,
                            "the C step is generated from the gains; drop controller=")
                )  # fmt: skip

            self.gains, self.controller, self.dt = gains, None, float(dt)
            self._c = CRunner(gains, dt=dt, dob_order=dob_order, reading=reading)
            self.reset, self.step = self._c.reset, self._c.step
            self.step_row, self.step_row_checked = self._c.step_row, self._c.step_row_checked
            return
        if controller is None:
            controller = controller_for(gains, dob_order=dob_order, reading=reading)
        if not isinstance(controller, Controller):
            raise ParameterError(
                message(
                    "controller",
                    "a fricjax Controller",
                    type(controller).__name__,
                    "use fricjax.controllers",
                )
            )
        self.gains, self.controller, self.dt = gains, controller, float(dt)
        g = jax.tree_util.tree_map(lambda x: jnp.asarray(x, float), gains)
        x0 = np.zeros(7)
        x0[1] = self.dt
        flat0, unravel = ravel_pytree(controller.init(g, Observation(*x0)))
        m = int(flat0.shape[0])

        # The state travels as one flat float64 vector with the effort appended: one device
        # buffer in, one out, read back without a dispatch (benchmarks/bench_runner.py: 2-3x
        # less overhead per call than a pytree state and a scalar output).
        def init(x):
            st = controller.init(g, Observation(*(x[i] for i in range(7))))
            return jnp.concatenate([ravel_pytree(st)[0], jnp.zeros(1)])

        def step(sv, x):
            st, tau, _ = controller.step(g, unravel(sv[:m]), Observation(*(x[i] for i in range(7))))
            return jnp.concatenate([ravel_pytree(st)[0], jnp.reshape(tau, (1,))])

        self._unravel = unravel
        self._init, self._step = jax.jit(init), jax.jit(step)
        self._sv = None
        self._x = np.zeros(7)

    @property
    def state(self):
        """The controller state (the controller's pytree), None before the first step (and
        with ``backend="c"``)."""
        if self._c is not None or self._sv is None:
            return None
        return self._unravel(self._sv[:-1])

    def reset(self, t, q, qd, q_ref, qd_ref, qdd_ref, dt=None) -> None:
        """Initialize the controller state on this observation (``controller.init``)."""
        self._sv = self._init(self._row(t, q, qd, q_ref, qd_ref, qdd_ref, dt))

    def _row(self, t, q, qd, q_ref, qd_ref, qdd_ref, dt):
        x = self._x
        x[0], x[1], x[2], x[3], x[4], x[5], x[6] = (
            t,
            self.dt if dt is None else dt,
            q,
            qd,
            q_ref,
            qd_ref,
            qdd_ref,
        )
        return x

    def step(self, t, q, qd, q_ref, qd_ref, qdd_ref, dt=None) -> float:
        """Commanded effort [N m] of this period for the measured ``q`` [rad], ``qd`` [rad/s] and
        the reference ``q_ref``, ``qd_ref``, ``qdd_ref``; ``dt`` [s] default the runner's."""
        return self.step_row(self._row(t, q, qd, q_ref, qd_ref, qdd_ref, dt))

    def step_row(self, row) -> float:
        """:meth:`step` on a float64 array ``(7,)`` in the order :data:`ROW`."""
        if self._sv is None:
            self._sv = self._init(row)
        self._sv = self._step(self._sv, row)
        return float(np.asarray(self._sv)[-1])

    def step_row_checked(self, row) -> float | None:
        """:meth:`step_row` that keeps the state when the period's new state or effort is not
        finite (a row too large for the controller's arithmetic, e.g. ``q = 1e308``): returns
        None and the runner is as it was before the call, so one bad row never poisons the
        later ones."""
        before = self._sv
        if self._sv is None:
            self._sv = self._init(row)
        sv = self._step(self._sv, row)
        flat = np.asarray(sv)
        if not np.all(np.isfinite(flat)):
            self._sv = before
            return None
        self._sv = sv
        return float(flat[-1])


# --------------------------------------------------------------------------------------------
# The drive and sensor stage for another simulator's mechanics


class SimulatedDrive:
    """:mod:`fricjax.drive`'s stage, stateful, numpy in and out, for a loop that advances
    another simulator's mechanics. Per period ``k``::

        q_meas, qd_meas = drive.sense(q_true)             # 1. encoder, velocity filter
        tau_cmd = runner.step(t, q_meas, qd_meas, ...)    # 2. control
        efforts = drive.act(tau_cmd, noise[k])            # 3.-6. delay, limit, noise, lag
        for tau_m in efforts: simulator.step(tau_m, dt / substeps)

    ``act`` returns the ``substeps`` motor efforts [N m] of the period (through the current lag)
    and ends the period. ``noise(key, n)`` draws the sequence ``simulate`` draws from ``key``.
    """

    def __init__(self, drive, *, dt: float = 1e-3, substeps: int = 10):

        dr.validate_drive(drive)
        self.drive, self.dt, self.substeps = drive, float(dt), int(substeps)
        h = self.dt / self.substeps
        beta = dr.filter_coefficient(drive.sensor.velocity_cutoff, self.dt)
        lag = dr.lag_gain(drive, h)
        n = self.substeps

        def sense(ds, q):
            return dr.sense(drive, ds, q, self.dt, beta)

        def act(ds, q_meas, qd_meas, tau_cmd, noise, dist):
            tau = dr.applied_effort(drive, ds, tau_cmd, noise, dist)

            def sub(tau_m, _):
                tau_m = dr.current_lag_step(tau_m, tau, lag)
                return tau_m, tau_m

            tau_m, efforts = jax.lax.scan(sub, ds.tau_lag, None, length=n)
            return dr.drive_update(ds, q_meas, qd_meas, tau_cmd, tau_m), efforts, tau

        self._sense, self._act = jax.jit(sense), jax.jit(act)
        self._init = jax.jit(lambda q0, qd0: dr.drive_init(drive, q0, qd0))
        self.state = None
        self.applied = math.nan  # the last period's applied effort tau[k] [N m]

    def reset(self, q0: float, qd0: float) -> None:
        """Start on the plant's position ``q0`` and the filter's velocity ``qd0``."""
        self.state = self._init(float(q0), float(qd0))

    def sense(self, q: float):
        """``(q_meas, qd_meas)`` of this period from the true motor position ``q``."""
        self._qm, self._qdm = self._sense(self.state, float(q))
        return float(self._qm), float(self._qdm)

    def act(self, tau_cmd: float, noise: float = 0.0, disturbance: float = 0.0) -> np.ndarray:
        """The motor efforts of the period's sub-steps, ``(substeps,)`` [N m]."""
        self.state, efforts, tau = self._act(
            self.state, self._qm, self._qdm, float(tau_cmd), float(noise), float(disturbance)
        )
        self.applied = float(tau)
        return np.asarray(efforts)

    def noise(self, key, n: int) -> np.ndarray:
        """The amplifier noise of ``n`` periods [N m], as :func:`fricjax.simulate.simulate`
        draws it from ``key``."""

        return np.asarray(effort_noise(self.drive, key, n))
