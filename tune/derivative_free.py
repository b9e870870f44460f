"""Derivative-free tuning (Nelder-Mead, CMA-ES) under the cost of :mod:`fricjax.tune.cost`, on
either kind of problem :func:`fricjax.tune.tune` takes:

* a :class:`fricjax.tune.tuner.Problem` (:func:`fricjax.tune.tuner.build_problem`): the gradient
  tuner's coordinates and batched objective (the same cost, plants and seeds as the trust region,
  so the methods compare on one score);
* a :class:`ScaleProblem` (the fair comparison's, :mod:`fricjax.compare`): the log-scales ``x_f``
  of named gain fields relative to a start (``field = start_f exp(x_f)``; an array field such as
  ``l`` scaled as a whole, which keeps its shape over the nodes) against an evaluator of ``N``
  plants; a candidate costs ``mean_rms (1 + 100 max(0, max_chatter / bound - 1))`` (the worst
  plant's chatter against the bound), 1 rad if any plant diverged, and is *feasible* when the
  worst plant meets the bound.

Both methods spend ``budget`` evaluations in all, split evenly over the starts (the rows of
``x_starts``); a call beyond the budget returns the diverged cost without simulating. Nelder-Mead
(scipy) starts from a simplex of steps ``step`` (default ``log 2``) along each coordinate; CMA-ES
(the ``cma`` package, the ``bench`` extra) measures the start itself, then generations of
``popsize`` candidates from ``sigma0``, each in one batched call on a :class:`Problem`. The
result is the best feasible candidate seen (never one that diverged); with a certificate, a
candidate that would become the best is certified first and, if rejected, returned to the search
as the diverged cost (a barrier), so the result passed the certificate.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import Any, NamedTuple

import jax.numpy as jnp
import numpy as np
from fricjax.tune.coordinates import concrete_gains
from fricjax.tune.cost import DIVERGED_COST, penalized
from fricjax.tune.optimizer import best_of, check
from fricjax.tune.result import TuneResult

from fricjax.errors import ParameterError, SpecError, message


def scale_gains(base, fields: Sequence[str], x):
    """``base`` with each named field multiplied by ``exp(x_f)`` (log-scale parameters).

    ``x``: ``(len(fields),)`` log-scales [-]; an array field (e.g. ``l``, ``(n,)``) is scaled
    as a whole.
    """
    upd = {}
    for f, xf in zip(fields, x):
        upd[f] = (
            jnp.asarray(getattr(base, f)) * jnp.exp(xf)
            if np.ndim(getattr(base, f))
            else float(getattr(base, f) * math.exp(float(xf)))
        )
    return base._replace(**upd)


class ScaleProblem(NamedTuple):
    """The log-scales of ``fields`` of ``start`` against ``evaluate(gains) -> (rms (N,) [rad],
    chatter (N,) [N m], diverged (N,))`` (module docstring); ``bound`` [N m]; ``x_starts (S,
    len(fields))`` the starting log-offsets; ``budget`` evaluations in all."""

    evaluate: Any
    start: Any
    fields: tuple
    bound: float
    x_starts: np.ndarray
    budget: int


def scale_problem(
    evaluate, start, fields: Sequence[str], *, bound: float, starts=(0.0,), budget: int = 150
) -> ScaleProblem:
    """A :class:`ScaleProblem`, checked: every start row is ``start``'s log-offset ``off`` on
    every field (``starts``: the offsets)."""
    fields = tuple(fields)
    if not fields:
        raise SpecError(
            message("fields", "at least one gain field to tune", fields, "e.g. ('kp', 'kd')")
        )
    for f in fields:
        if f not in start._fields:
            raise ParameterError(
                message("fields", f"fields of {type(start).__name__}", f, "name a gain field")
            )
    starts = tuple(float(s) for s in starts)
    if not (isinstance(budget, int) and budget >= 2 * len(starts)):
        raise ParameterError(
            message("budget", f"an integer >= {2 * len(starts)}", budget, "a few per start")
        )
    if not (bound > 0):
        raise ParameterError(message("bound", "a chatter bound > 0 [N m]", bound, "e.g. 2e-3"))
    x_starts = np.stack([np.full(len(fields), off) for off in starts])
    return ScaleProblem(evaluate, start, fields, float(bound), x_starts, budget)


class _Run:
    """The bookkeeping of one derivative-free run: the budget, the history, the best feasible
    (and certified) candidate."""

    def __init__(self, measure, certify, gains_of, budget, progress, stop=None):
        self.measure, self.certify, self.gains_of = measure, certify, gains_of
        self.budget, self.progress, self.stop = budget, progress, stop
        self.timed_out = False  # stop() ended the run (asked once per evaluation batch)
        self.history: list = []
        self.best = None  # (cost, x, rms, extra, start)
        self.n_cert = 0
        self.start = 0  # the start being searched from

    def costs(self, X):
        """Costs of the rows of ``X`` (the search sees a rejected best as the barrier)."""
        X = np.atleast_2d(np.asarray(X, float))
        if self.stop is not None and self.history and not self.timed_out and self.stop():
            self.budget = len(self.history)  # the time is up: spend no more evaluations
            self.timed_out = True
        n = min(len(X), max(self.budget - len(self.history), 0))
        out = [DIVERGED_COST] * len(X)
        for i, (c, rms, ok, extra) in enumerate(self.measure(X[:n]) if n else []):
            seen = c  # what the search sees: a rejected best is the barrier
            if ok and (self.best is None or c < self.best[0]):
                if self._certified(X[i]):
                    self.best = (c, np.array(X[i], float), rms, extra, self.start)
                    if hasattr(self.progress, "set_postfix"):  # as the trust region reports it
                        self.progress.set_postfix(cost=f"{c:.6g}")
                else:
                    seen = DIVERGED_COST
            self.history.append(
                {"evaluation": len(self.history), "cost": c, "rms": rms, "feasible": bool(ok),
                 "rejected": seen != c, "x": [float(v) for v in X[i]]}
            )  # fmt: skip
            out[i] = seen
            if self.progress is not None:
                self.progress.update(1)
        return out

    def _certified(self, x) -> bool:
        if self.certify is None:
            return True

        self.n_cert += 1
        return bool(check(self.certify, [self.gains_of(x)]).ok[0])


def _nelder_mead(run: _Run, x_starts, step):
    """scipy's Nelder-Mead from each start with simplex steps ``step``, ``budget / S``
    evaluations each. Under a time budget (``run.stop``) a collapsed simplex starts again
    around the best certified point with steps ``min(step, 0.25)`` until the time is up, as
    the benchmark's Nelder-Mead does: scipy's stop (``xatol``) is a size, not an optimum."""
    from scipy.optimize import minimize

    n = x_starts.shape[1]
    per = run.budget // len(x_starts)

    def f(x):
        c = run.costs(x)[0]
        if run.timed_out:
            raise _Spent  # the time is up (run.costs ended the budget)
        return c

    def simplex_from(x0, h):
        simplex = np.vstack([x0] + [x0 + h * np.eye(n)[i] for i in range(n)])
        minimize(f, x0, method="Nelder-Mead",
                 options={"maxfev": per, "initial_simplex": simplex, "xatol": 1e-3,
                          "fatol": 1e-9})  # fmt: skip

    try:
        for run.start, x0 in enumerate(x_starts):
            simplex_from(x0, step)
        while run.stop is not None and run.best is not None and len(run.history) < run.budget:
            run.start = run.best[4]
            simplex_from(run.best[1], min(step, 0.25))
    except _Spent:
        return


class _Spent(Exception):
    """A derivative-free run's time budget ended inside scipy's loop."""


def own_randn(seed: int):
    """CMA-ES's sampler ``randn(lam, n)`` from its own generator: pycma's ``seed`` option
    seeds numpy's global state, which every CMA-ES (and anything else) in the process shares,
    so two runs side by side (the race, the benchmark) would draw each other's numbers."""
    rng = np.random.default_rng(seed)
    return lambda lam, n: rng.standard_normal((lam, n))


def _cma(run: _Run, x_starts, sigma0, popsize, seed):
    try:
        import cma
    except ImportError as err:
        raise ParameterError(
            message(
                "method",
                "the cma package for method='cma'",
                "not installed",
                "pip install cma (a dependency of fricjax)",
            )
        ) from err
    per = run.budget // len(x_starts)
    for run.start, x0 in enumerate(x_starts):
        used = len(run.history)
        run.costs(x0)  # the start itself: the first of its evaluations
        opts = {"randn": own_randn(seed + 1), "verbose": -9, "maxfevals": per}
        if popsize:
            opts["popsize"] = int(popsize)
        es = cma.CMAEvolutionStrategy(np.asarray(x0, float), float(sigma0), opts)
        while not es.stop() and len(run.history) - used < per:
            X = np.array(es.ask())
            X = X[: per - (len(run.history) - used)]
            c = run.costs(X)
            if len(X) < es.popsize or len(run.history) >= run.budget:  # the budget ended
                break
            es.tell(list(X), list(c))


def run_derivative_free(
    method: str,
    measure,
    x_starts,
    *,
    budget: int,
    gains_of,
    names: tuple,
    certify=None,
    step: float = math.log(2.0),
    sigma0: float = 0.3,
    popsize: int | None = None,
    seed: int = 0,
    progress=None,
    task: int = 0,
    bound: float | None = None,
    stop=None,
) -> TuneResult:
    """``method`` ("nelder-mead" or "cma") on ``measure(X (k, P)) -> [(cost, mean rms,
    feasible, (rms (N,), chatter (N,)) or None)]`` from the rows of ``x_starts (S, P)``
    (module docstring); ``gains_of(x)`` the gains of coordinates ``x``; ``stop()`` -> True ends
    the run before its next evaluation (e.g. a wall-time budget; the first is always made)."""
    x_starts = np.atleast_2d(np.asarray(x_starts, float))
    t = time.perf_counter()
    run = _Run(measure, certify, gains_of, int(budget), progress, stop)
    if method == "nelder-mead":
        _nelder_mead(run, x_starts, step)
    else:
        _cma(run, x_starts, sigma0, popsize, seed)
    if run.best is None:
        where = "" if bound is None else f" meets the chatter bound {bound:g} N m on every plant"
        raise ParameterError(
            message(
                "start",
                f"a start from which some run{where or ' runs'} without diverging"
                + (" and passes the certificate" if certify is not None else ""),
                "none found",
                "start from gains that run stably, or relax the bound",
            )
        )
    c, x, rms, extra, best_start = run.best
    h0 = run.history[0]
    return TuneResult(
        gains_of(x),
        x,
        float(h0["rms"]),
        float(rms),
        float(h0["cost"]),
        float(c),
        run.history,
        len(run.history),
        run.n_cert,
        "time budget spent" if run.timed_out
        else f"budget of {run.budget} evaluations spent" if len(run.history) >= run.budget
        else "converged before the budget",
        best_start,
        tuple(names),
        0,
        time.perf_counter() - t,
        task,
        method,
        None if extra is None else extra[0],
        None if extra is None else extra[1],
    )  # fmt: skip


def scale_measure(p: ScaleProblem):
    """The candidate measurement of a :class:`ScaleProblem` (module docstring), one
    ``evaluate`` call per candidate."""

    def measure(X):
        out = []
        for x in X:
            rms, ch, div = (np.asarray(a) for a in p.evaluate(scale_gains(p.start, p.fields, x)))
            if div.any() or not np.all(np.isfinite(rms)):
                out.append((DIVERGED_COST, math.nan, False, None))
                continue
            m, worst = float(np.mean(rms)), float(np.max(ch))
            out.append((penalized(m, worst / p.bound, 0.0), m, worst <= p.bound, (rms, ch)))
        return out

    return measure


def problem_measure(objective, task: int, pad: int | None = None):
    """The candidate measurement of task ``task`` of a :class:`fricjax.tune.tuner.Problem`:
    its batched objective's cost, mean RMS and diverged runs (feasible: no run diverged)."""

    def measure(X):
        k = len(X)
        Xp = X if pad is None or k == pad else np.concatenate([X, np.repeat(X[:1], pad - k, 0)])
        e = objective.evaluate(jnp.asarray(Xp), jnp.full(len(Xp), task))
        c, r, d = (np.asarray(a)[:k] for a in (e.cost, e.rms, e.diverged))
        return [(float(c[i]), float(r[i]), bool(d[i] == 0 and np.isfinite(c[i])), None)
                for i in range(k)]  # fmt: skip

    return measure


def popsize_of(method: str, popsize, problem) -> int:
    """The batch a derivative-free method's objective is compiled for: CMA-ES's population
    (its default ``4 + floor(3 ln P)`` when not given), 1 for Nelder-Mead."""
    if method != "cma":
        return 1
    return int(popsize) if popsize else 4 + int(3 * math.log(len(problem.layout.names)))


def task_starts(problem, t: int, rows: int) -> np.ndarray:
    """The starts ``(S, P)`` of task ``t`` moved into the certified set
    (:func:`certified_starts`, the cheapest restored point measured in batches of ``rows``)."""
    template, cert = _task_parts(problem, t)
    tasks = np.zeros(len(problem.x_starts), int) if problem.tasks is None else problem.tasks
    return certified_starts(
        problem.x_starts[tasks == t],
        cert,
        lambda x: concrete_gains(template, problem.layout, x),
        lambda X: best_of(problem.objective, X, t, rows),
    )


def _task_parts(problem, t: int):
    """``(template, certificate)`` of task ``t`` of a :class:`fricjax.tune.tuner.Problem`."""
    templates = list(problem.templates) or [problem.start]
    certs = problem.certifier
    return templates[t], certs[t] if isinstance(certs, list | tuple) else certs


def certified_starts(x_starts, cert, gains_of, pick=None):
    """The starts ``(S, P)`` with each one outside the certified set moved into it by the
    certificate's ``restore`` (its feedback gains re-synthesized), as the trust region moves its
    starts: of the points restore returns, ``pick(X (k, P)) -> x`` keeps one (the search's
    :func:`fricjax.tune.optimizer.best_of`, the cheapest; None: the first); a start that cannot
    be moved is kept (the search's barrier then rejects it)."""
    if cert is None or not hasattr(cert, "restore"):
        return x_starts
    out = []
    for x in x_starts:
        if not check(cert, [gains_of(x)]).ok[0]:
            X = cert.restore(x)[0]
            if X is not None:
                X = np.atleast_2d(X)
                x = X[0] if pick is None else pick(X)
        out.append(np.asarray(x, float))
    return np.stack(out)


def run_task(problem, t: int, method: str, x_starts, *, budget: int, step, sigma0, popsize,
             seed: int = 0, progress=None, stop=None) -> TuneResult:  # fmt: skip
    """Task ``t`` of a :class:`fricjax.tune.tuner.Problem` by ``method`` from ``x_starts (S, P)``
    (:func:`run_derivative_free` on its objective, its layout and its certificate of task
    ``t``); what :func:`fricjax.tune.tune` and the portfolio's race run."""
    template, cert = _task_parts(problem, t)
    return run_derivative_free(
        method,
        problem_measure(problem.objective, t, pad=popsize if method == "cma" else None),
        x_starts,
        budget=budget,
        gains_of=lambda x: concrete_gains(template, problem.layout, x),
        names=problem.layout.names,
        certify=cert,
        step=step,
        sigma0=sigma0,
        popsize=popsize,
        seed=seed,
        progress=progress,
        task=t,
        stop=stop,
    )
