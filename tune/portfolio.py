"""``method="best"`` of :func:`fricjax.tune.tune`: the certified trust region, then CMA-ES from
its result, under one wall-time budget.

Why both (``benchmarks/bench_tune.py``, docs/tune.md): over seeds, the Gauss-Newton trust region
descends fastest from the start and is the strongest on the robust (CVaR) problem, but it stalls
where the objective is flat at the scale of an encoder count, while CMA-ES keeps improving there
(the nominal problem). So the budget ``seconds`` is spent in two phases on the same cost, plants
and certificate:

1. the trust region (:func:`fricjax.tune.tuner.run_batch`, every accepted iterate certified)
   until it converges or ``split x seconds`` have passed;
2. per task, CMA-ES (:mod:`fricjax.tune.derivative_free`, the extreme barrier of the
   certificate) from the trust region's result with step ``sigma0`` for the rest of the budget;
   its first evaluation is that result itself, so the answer is never worse than phase 1's.

Without the ``cma`` package phase 2 is Nelder-Mead (initial simplex steps ``step``). The
result is phase 2's best certified point, with phase 1's start as its initial cost and both
phases' counts; ``method`` names both, ``stopped`` says why each phase ended.
"""

from __future__ import annotations

import math
import time

from fricjax.tune.derivative_free import popsize_of, run_task
from fricjax.tune.result import TuneResult
from fricjax.tune.tuner import Problem, run_batch

#: Evaluations phase 2 may spend at most (the time budget ends it first).
_MAX_EVALS = 10**6


def _polisher() -> str:
    try:
        import cma  # noqa: F401
    except ImportError:
        return "nelder-mead"
    return "cma"


def run_best(
    problem: Problem,
    seconds: float,
    *,
    split: float = 0.5,
    sigma0: float = 0.1,
    step: float = 0.25,
    popsize: int | None = None,
    seed: int = 0,
    clock=time.perf_counter,
    progress=None,
) -> list[TuneResult]:
    """The two phases of the module docstring on ``problem`` within ``seconds`` [s] of
    ``clock()`` (a function returning seconds; the benchmark passes its own clock); one
    :class:`TuneResult` per task. ``split`` in (0, 1]: phase 1's share of the budget at most."""
    t0 = clock()
    left = lambda: seconds - (clock() - t0)  # noqa: E731
    first = run_batch(problem, progress=progress, stop=lambda: clock() - t0 > split * seconds)
    method = _polisher()
    out = []
    for t, res in enumerate(first):
        if left() <= 0:
            out.append(res._replace(method=f"best (trust-region; no time left for {method})"))
            continue
        pad = popsize_of("cma", popsize, problem) if method == "cma" else None
        # the tasks still to polish share what is left equally
        deadline = clock() + left() / (len(first) - t)
        polished = run_task(problem, t, method, res.x[None], budget=_MAX_EVALS, step=step,
                            sigma0=sigma0, popsize=pad, seed=seed, progress=progress,
                            stop=lambda d=deadline: clock() >= d)  # fmt: skip
        out.append(_joined(res, polished, method))
    return out


def _joined(first: TuneResult, second: TuneResult, method: str) -> TuneResult:
    """Phase 2's result with phase 1's start and both phases' counts."""
    better = second.cost_final < first.cost_final or not math.isfinite(first.cost_final)
    best = second if better else first
    return best._replace(
        rms_initial=first.rms_initial,
        cost_initial=first.cost_initial,
        history=[
            *({"phase": "trust-region", **h} for h in first.history),
            *({"phase": method, **h} for h in second.history),
        ],
        n_sims=first.n_sims + second.n_sims,
        n_lmi=first.n_lmi + second.n_lmi,
        stopped=f"trust region: {first.stopped}; {method}: {second.stopped}",
        best_start=first.best_start,
        n_model_runs=first.n_model_runs,
        seconds=first.seconds + second.seconds,
        method=f"best (trust-region, then {method})",
    )
