"""The one result of :func:`fricjax.tune.tune`, whatever the method."""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np


class TuneResult(NamedTuple):
    """Outcome of one task (joint) of a tuning: the best accepted gains over its starts.

    ``x`` are the tuned coordinates of the problem (the layout's for a :class:`Problem`, the
    log-scales of the fields for a :class:`fricjax.tune.derivative_free.ScaleProblem`); RMS
    and costs in rad (:mod:`fricjax.tune.cost`); ``rms_plants`` / ``chatter_plants`` ``(N,)``
    the result's RMS [rad] and chatter [N m] per training plant where the method measured them
    (derivative-free methods), else None.
    """

    gains: Any
    x: np.ndarray  # best tuned coordinates, shape (P,)
    rms_initial: float  # mean RMS tracking error of the start over the plants [rad]
    rms_final: float  # mean RMS tracking error of the result over the plants [rad]
    cost_initial: float  # cost of the start [rad]
    cost_final: float  # cost of the result [rad]
    history: list  # one dict per accepted iterate (trust region) or per evaluation
    n_sims: int  # forward runs (all tasks for the trust region; candidates x plants x seeds)
    n_lmi: int  # certificate checks
    stopped: str  # why the search stopped
    best_start: int
    names: tuple  # the names of the coordinates of x
    n_model_runs: int = 0  # runs with their tangents (jacfwd), all tasks
    seconds: float = 0.0  # wall time of the search [s]
    task: int = 0
    method: str = "trust-region"
    rms_plants: np.ndarray | None = None  # (N,) [rad]
    chatter_plants: np.ndarray | None = None  # (N,) [N m]
