"""``method="best"`` of :func:`fricjax.tune.tune`: the certified trust region, CMA-ES and
Nelder-Mead race from the same certified start under one wall-time budget, the time going to
the one projected to end lowest.

Why (``benchmarks/bench_tune.py``, docs/tune.md): which method is strongest depends on the
problem and on how many forward passes the budget buys. The Gauss-Newton trust region descends
fastest when its model holds, but it stalls where the objective is flat or jumpy at the scale
of an encoder count (the chatter bound, where the optimum lies, is crossed by steps of 1e-3);
CMA-ES keeps improving there when the budget buys many generations, and Nelder-Mead, frugal
with evaluations, gets furthest when it buys few (many plants, a loaded machine). Neither is
known in advance, so all three run:

1. the problem's starts are moved into the certified set once (the certificate's ``restore``,
   the cheapest restored point: :func:`fricjax.tune.derivative_free.task_starts`);
2. the trust region (:func:`fricjax.tune.tuner.run_batch`, every task in one batch, every
   accepted iterate certified), CMA-ES (step ``sigma0``) and Nelder-Mead (initial simplex
   steps ``step``) (:func:`fricjax.tune.derivative_free.run_task`, the certificate's extreme
   barrier, the tasks in turn, each an even share of the search's time) run in threads that
   take turns: one runs at a time, each hands over after every iteration / generation /
   evaluation, and each search's clock counts its own turns only. Until every search is
   judged (each has run ``window x seconds / 2``), the next turn goes to the search with the
   smallest clock; then to the one whose best cost, carried to the end of the race at its
   recent rate, is lowest: ``c exp(-r R)``, ``r = ln(c(u - w u) / c(u)) / (w u)`` over the
   last ``w = window`` share of its clock ``u``, ``R`` the race's time left. So a search that
   lags and does not catch up (stalled, or crawling) cedes its time, and one that falls fast
   enough to overtake gets it back. A search that ends (the trust region converged, CMA-ES's
   own stop) cedes the rest;
3. the race ends when the clocks add up to ``seconds``; per task the lowest certified cost
   wins.

Without the ``cma`` package only the trust region and Nelder-Mead race. The result has the
certified start's cost as its initial cost and every search's counts; ``history`` labels each
entry's ``phase``, ``stopped`` says why each search ended and how much of the race it ran.
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np
from fricjax.tune.derivative_free import popsize_of, problem_measure, run_task, task_starts
from fricjax.tune.result import TuneResult
from fricjax.tune.tuner import Problem, run_batch

#: Evaluations CMA-ES may spend at most (the time budget ends it first).
_MAX_EVALS = 10**6
_TR = "trust-region"


def _rivals() -> tuple[str, ...]:
    """The derivative-free searches of the race: CMA-ES (if installed) and Nelder-Mead."""
    try:
        import cma  # noqa: F401
    except ImportError:
        return ("nelder-mead",)
    return ("cma", "nelder-mead")


class _Race:
    """The turns of the racing searches (module docstring, step 2): one runs at a time; a
    search hands over at its stop check and gets its next turn when :meth:`_next` names it."""

    def __init__(self, names, seconds: float, clock, window: float, start_cost=None):
        self.seconds, self.clock, self.window = seconds, clock, window
        self.cv = threading.Condition()
        self.used = dict.fromkeys(names, 0.0)  # each search's own clock [s]
        # (its clock [s], its lower cost) at each fall, from the start's cost where known
        first = [] if start_cost is None else [(0.0, start_cost)]
        self.trace = {n: list(first) for n in names}
        self.alive, self.turn, self.t_in = set(names), names[0], clock()

    def abort(self) -> None:
        """End the race: every search stops at its next hand-over."""
        self.seconds = -math.inf

    def over(self) -> bool:
        return sum(self.used.values()) >= self.seconds

    def left(self) -> float:
        return self.seconds - sum(self.used.values())

    def enter(self, name) -> None:
        with self.cv:
            self.cv.wait_for(lambda: self.turn == name)
            self.t_in = self.clock()

    def new_task(self, name) -> float:
        """``name`` begins another task (its own costs); returns its clock [s]."""
        self.trace[name] = []
        return self.used[name]

    def report(self, name, cost: float) -> None:
        """``name``'s best cost so far (its progress reports it)."""
        tr = self.trace[name]
        if not tr or cost < tr[-1][1]:
            tr.append((self.used[name] + self.clock() - self.t_in, cost))

    def rate(self, name) -> float | None:
        """How fast ``name``'s best cost falls: ``ln(c(u - w u) / c(u)) / (w u)`` [1/s] over the
        last ``w = window`` share of its clock ``u`` (``c(0)`` the start's cost); None (not
        judged yet) before it has run ``window x seconds / 2``."""
        u, tr = self.used[name], self.trace[name]
        then = [c for t, c in tr if t <= (1 - self.window) * u]
        if u < self.window * self.seconds / 2 or not then or not tr[-1][1] > 0:
            return None
        return math.log(then[-1] / tr[-1][1]) / (self.window * u)

    def hand_over(self, name) -> bool:
        """Charge ``name``'s turn, give the next one, wait for ``name``'s; True: time is up."""
        with self.cv:
            self.used[name] += self.clock() - self.t_in
            if not self.over():
                self.turn = self._next()
                self.cv.notify_all()
                self.cv.wait_for(lambda: self.turn == name)
            self.t_in = self.clock()
            return self.over()

    def leave(self, name) -> None:
        with self.cv:
            self.used[name] += self.clock() - self.t_in
            self.alive.discard(name)
            self.turn = self._next() if self.alive else None
            self.t_in = self.clock()
            self.cv.notify_all()

    def projected(self, name) -> float | None:
        """``name``'s best cost carried to the end of the race at its rate: ``c exp(-r R)``,
        ``R`` the race's time left [s]; None while it is not judged."""
        r = self.rate(name)
        return None if r is None else self.trace[name][-1][1] * math.exp(-r * max(self.left(), 0))

    def _next(self):
        """The search of the lowest projected cost once every search still running is judged,
        else (and on a tie) the one with the smallest clock."""
        order = sorted(self.alive, key=lambda n: self.used[n])
        proj = [self.projected(n) for n in order]
        if None in proj:
            return order[0]
        return order[int(np.argmin(proj))]  # the first of the lowest: the smaller clock


class _Reporter:
    """The progress a search reports to: its best cost to the race, everything to the user's
    progress bar (if any)."""

    def __init__(self, race: _Race, name: str, progress):
        self.race, self.name, self.progress = race, name, progress

    def update(self, n=1):
        if self.progress is not None:
            self.progress.update(n)

    def set_postfix(self, **kw):
        if "cost" in kw:
            self.race.report(self.name, float(kw["cost"]))
        if self.progress is not None:
            self.progress.set_postfix(**kw)


def run_best(
    problem: Problem,
    seconds: float,
    *,
    sigma0: float = 0.3,
    step: float = math.log(2.0),
    window: float = 1 / 3,
    popsize: int | None = None,
    seed: int = 0,
    clock=time.perf_counter,
    progress=None,
) -> list[TuneResult]:
    """The race of the module docstring on ``problem`` within ``seconds`` [s] of ``clock()``
    (a function returning seconds; the benchmark passes its own clock); one
    :class:`TuneResult` per task. ``sigma0`` [-]: CMA-ES's step in the problem's coordinates,
    ``step`` [-] Nelder-Mead's initial simplex step;
    ``window`` in (0, 1): the share of a search's clock its rate is measured over."""
    rivals = _rivals()
    pad = popsize_of("cma", popsize, problem) if "cma" in rivals else None
    n = len(problem.templates) or 1
    tasks = np.zeros(len(problem.x_starts), int) if problem.tasks is None else problem.tasks
    X = np.array(problem.x_starts, float)
    for t in range(n):
        X[tasks == t] = task_starts(problem, t, pad or 1)
    restored = problem._replace(x_starts=X)
    # every search begins at the start's cost: a search's rate is judged from there until its
    # own costs reach back a window (a trust-region iteration may outlast the window)
    first = min(c for c, *_ in problem_measure(problem.objective, 0, pad)(X[tasks == 0]))
    race = _Race([_TR, *rivals], seconds, clock, window, start_cost=first)
    out: dict = {}

    def trust_region():
        out[_TR] = run_batch(restored, progress=_Reporter(race, _TR, progress),
                             stop=lambda: race.hand_over(_TR))  # fmt: skip

    def derivative_free(method):
        res = []
        for t in range(n):
            u0 = race.new_task(method) if t else race.used[method]

            def stop(t=t, u0=u0):  # the race's end, or this task's even share of its time
                if race.hand_over(method):
                    return True
                ahead = race.left() / len(race.alive)  # its time to come
                mine = race.used[method] - u0
                return t < n - 1 and mine >= (mine + ahead) / (n - t)

            res.append(run_task(restored, t, method, X[tasks == t], budget=_MAX_EVALS,
                                step=step, sigma0=sigma0, popsize=pad if method == "cma" else None,
                                seed=seed, progress=_Reporter(race, method, progress),
                                stop=stop))  # fmt: skip
        out[method] = res

    errors = []
    fns = [(_TR, trust_region)] + [(m, lambda m=m: derivative_free(m)) for m in rivals]
    threads = [threading.Thread(target=_raced(race, name, fn, errors), daemon=True)
               for name, fn in fns]  # fmt: skip
    for th in threads:
        th.start()
    try:
        for th in threads:
            while th.is_alive():  # a timed join: Ctrl-C reaches the main thread
                th.join(0.2)
    except BaseException:
        race.abort()  # no search goes on in the background
        raise
    if errors:
        raise errors[0]
    clocks = {name: f"{u:.1f} s" for name, u in race.used.items()}
    return [_joined([(name, out[name][t]) for name, _ in fns], clocks) for t in range(n)]


def _raced(race: _Race, name: str, fn, errors: list):
    """``fn`` run in its turns by ``race``; an exception is kept for the caller and ends the
    race (the other search stops at its next hand-over, then the caller raises)."""

    def body():
        race.enter(name)
        try:
            fn()
        except BaseException as err:  # noqa: BLE001 - re-raised in the caller's thread
            errors.append(err)
            race.abort()  # the other search stops at its next hand-over
        finally:
            race.leave(name)

    return body


def _best(results) -> TuneResult:
    """The result of the lowest finite cost (the first on ties)."""
    finite = [r for r in results if math.isfinite(r.cost_final)] or list(results)
    return min(finite, key=lambda r: r.cost_final)


def _joined(parts, clocks: dict) -> TuneResult:
    """One task's result over the racing searches ``[(name, TuneResult)]``: the best one,
    with the first's start, every search's counts and history, and their ``clocks``."""
    first, best = parts[0][1], _best([r for _, r in parts])
    return best._replace(
        rms_initial=first.rms_initial,
        cost_initial=first.cost_initial,
        history=[{"phase": name, **h} for name, r in parts for h in r.history],
        n_sims=sum(r.n_sims for _, r in parts),
        n_lmi=sum(r.n_lmi for _, r in parts),
        stopped="; ".join(f"{name}: {r.stopped} ({clocks[name]} of the race)" for name, r in parts),
        best_start=first.best_start,
        n_model_runs=sum(r.n_model_runs for _, r in parts),
        seconds=sum(r.seconds for _, r in parts),
        method=f"best ({', '.join(name for name, _ in parts)} raced, {best.method} won)",
    )
