"""The one tuning entry point, :func:`tune`: one problem, three methods, one :class:`TuneResult`.

```python
from fricjax.tune import build_problem, tune

problem = build_problem(joint, plants=4, certificate="sampled")
result = tune(problem)                           # certified Gauss-Newton trust region
result = tune(problem, method="nelder-mead", budget=300)
result = tune(problem, method="cma", budget=300, certificate=None)
result = tune(problem, method="best", seconds=120)  # the three race
```

Every method minimizes the cost of :mod:`fricjax.tune.cost` on the problem's training plants
(:mod:`fricjax.tune.plants`); ``"trust-region"`` is :func:`fricjax.tune.tuner.run_batch` (every
accepted iterate certified), ``"nelder-mead"`` and ``"cma"`` are
:mod:`fricjax.tune.derivative_free` (the result certified; CMA-ES by the ``cma`` package);
``"best"`` is :mod:`fricjax.tune.portfolio` (the trust region, CMA-ES and Nelder-Mead race
from the same certified start in one wall-time budget ``seconds``, the time going to the one
projected to end lowest, the lowest certified cost winning; how it ranks over seeds:
docs/tune.md). A
:class:`fricjax.tune.derivative_free.ScaleProblem` (the fair comparison's log-scales of gain fields)
takes the derivative-free methods only.
"""

from __future__ import annotations

import math

from fricjax.tune.derivative_free import (
    ScaleProblem,
    popsize_of,
    run_derivative_free,
    run_task,
    scale_gains,
    scale_measure,
    task_starts,
)
from fricjax.tune.result import TuneResult
from fricjax.tune.tuner import Problem, run_batch, with_certificate

from fricjax.errors import FricjaxTypeError, SpecError, message

METHODS = ("trust-region", "nelder-mead", "cma", "best")
#: ``method="best"``'s wall-time budget when ``seconds`` is not given [s].
BEST_SECONDS = 120.0
_PROBLEMS = object()  # ``certificate`` not given: the problem's own


def tune(
    problem,
    method: str = "trust-region",
    *,
    certificate=_PROBLEMS,
    budget: int | None = None,
    step: float = math.log(2.0),
    sigma0: float = 0.3,
    popsize: int | None = None,
    seed: int = 0,
    progress=None,
    seconds: float | None = None,
    **search,
) -> TuneResult | list[TuneResult]:
    """Tune ``problem`` by ``method`` (module docstring).

    ``problem``: a :class:`fricjax.tune.tuner.Problem` (:func:`fricjax.tune.build_problem`) or a
    :class:`ScaleProblem`. ``certificate``: the problem's own when not given; else any form
    :func:`fricjax.tune.tuner.build_problem` takes (None: none). ``budget``: evaluations per
    task of the derivative-free methods (default 150; a :class:`ScaleProblem` has its own),
    split over the starts; the trust region counts iterations instead (``TuneSettings.steps``)
    and takes :func:`fricjax.tune.tuner.run_batch`'s keywords (``checkpoint``, ``resume``,
    ``stop``, ...) in ``search``. ``step`` [-]: Nelder-Mead's initial simplex step in the
    problem's coordinates, ``sigma0`` [-] and ``popsize``: CMA-ES's, ``seed`` its random seed.
    ``seconds`` [s]: ``method="best"``'s wall-time budget (default :data:`BEST_SECONDS`; its CMA-ES
    takes ``sigma0``, ``popsize`` and ``seed``, its Nelder-Mead ``step``). Returns the
    :class:`TuneResult` of a one-joint problem, one per joint of a problem over several.
    """
    if method not in METHODS:
        raise SpecError(message("method", f"one of {METHODS}", method, "e.g. 'nelder-mead'"))
    if seconds is not None and method != "best":
        raise SpecError(
            message("seconds", "None unless method='best'", seconds, "drop it, or pass budget")
        )
    if isinstance(problem, ScaleProblem):
        return _tune_scaled(problem, method, certificate, budget, step, sigma0, popsize, seed,
                            progress, search)  # fmt: skip
    if not isinstance(problem, Problem):
        raise FricjaxTypeError(
            message(
                "problem",
                "a Problem (fricjax.tune.build_problem) or a ScaleProblem",
                type(problem).__name__,
                "build one with fricjax.tune.build_problem(joint, ...)",
            )
        )
    if certificate is not _PROBLEMS:
        problem = with_certificate(problem, certificate)
    if method == "best":
        out = _tune_best(problem, budget, seconds, step, sigma0, popsize, seed, progress, search)
    elif method == "trust-region":
        if budget is not None:
            raise SpecError(
                message(
                    "budget",
                    "None for the trust region (it counts iterations)",
                    budget,
                    "build the problem with settings=TuneSettings(steps=N)",
                )
            )
        out = run_batch(problem, progress=progress, **search)
    else:
        _no_search_keywords(search, method)
        out = [
            _tune_task(
                problem,
                t,
                method,
                150 if budget is None else budget,
                step,
                sigma0,
                popsize,
                seed,
                progress,
            )  # fmt: skip
            for t in range(len(problem.templates) or 1)
        ]
    return out[0] if len(out) == 1 else out


def _tune_best(problem, budget, seconds, step, sigma0, popsize, seed, progress, search):
    from fricjax.tune.portfolio import run_best

    if budget is not None:
        raise SpecError(
            message("budget", "None for method='best' (it has a time budget)", budget,
                    "pass seconds=S")
        )  # fmt: skip
    _no_search_keywords(search, "best")
    seconds = BEST_SECONDS if seconds is None else float(seconds)
    if not (seconds > 0 and math.isfinite(seconds)):
        raise SpecError(message("seconds", "a time budget > 0 [s]", seconds, "e.g. 120"))
    return run_best(problem, seconds, step=step, sigma0=sigma0, popsize=popsize, seed=seed,
                    progress=progress)  # fmt: skip


def _no_search_keywords(search: dict, method: str) -> None:
    if search:
        raise SpecError(
            message(
                "keywords",
                f"none of the trust region's for method={method!r}",
                sorted(search),
                "drop them, or use method='trust-region'",
            )
        )


def _tune_task(problem: Problem, t: int, method, budget, step, sigma0, popsize, seed, progress):
    """One task of a :class:`Problem` by a derivative-free method, from its starts moved into
    the certified set (:func:`task_starts`)."""
    starts = task_starts(problem, t, popsize_of(method, popsize, problem))
    return run_task(problem, t, method, starts, budget=budget, step=step, sigma0=sigma0,
                    popsize=popsize, seed=seed, progress=progress)  # fmt: skip


def _tune_scaled(p: ScaleProblem, method, certificate, budget, step, sigma0, popsize, seed,
                 progress, search):  # fmt: skip
    if method in ("trust-region", "best"):
        raise SpecError(
            message(
                "method",
                "'nelder-mead' or 'cma' for a ScaleProblem (it has no gradient model)",
                method,
                "build a Problem with fricjax.tune.build_problem for the trust region",
            )
        )
    _no_search_keywords(search, method)
    return run_derivative_free(
        method,
        scale_measure(p),
        p.x_starts,
        budget=p.budget if budget is None else budget,
        gains_of=lambda x: scale_gains(p.start, p.fields, x),
        names=p.fields,
        certify=None if certificate is _PROBLEMS else certificate,
        step=step,
        sigma0=sigma0,
        popsize=popsize,
        seed=seed,
        progress=progress,
        bound=p.bound,
    )
