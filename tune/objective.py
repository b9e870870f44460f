"""The batched tuning objective: many joints x starts x candidates x plants x noise seeds in one
vmapped, jitted call, with a Gauss-Newton model of the cost from forward-mode residual Jacobians.

Tasks. A *task* ``j`` is one joint to tune: a gains template ``g_j`` (any gains NamedTuple that
:func:`fricjax.controllers.controller_for` runs) and ``N`` plants (the joint and ``N - 1``
perturbed copies), each simulated under ``K`` torque-noise seeds (``M = N K`` runs per
candidate). All tasks share the :class:`fricjax.tune.tuner.Layout` (the same fields and entry
pattern) so their coordinates ``x`` have one length ``P``; templates and plants are stacked
along a leading task axis and a row of a batch names its task by an integer index.

Cost of one run ``m`` on the window ``t >= t0`` (``n`` samples):

* residuals ``r_e = (q - q_ref) / sqrt(n)`` [rad] (so ``rms = |r_e|``), ``r_c = diff(tau_cmd)
  / sqrt(n - 1)`` [N m] (``chatter = |r_c|``, :func:`fricjax.metrics.chatter`) and ``r_u =
  tau_cmd / sqrt(n)`` [N m] (``effort = |r_u|``);
* ``c_m = rms (1 + w h(chatter / bound - 1)) + effort_weight effort``, the cost of
  :mod:`fricjax.tune.cost` (``w = 100``, ``h`` :func:`chatter_hinge`, ``s = 0.02``: the fair
  comparison's ``max(0, x)`` with its kink rounded above the bound), so the cost is the RMS
  alone at or under the bound (the tuner may go
  up to it; the bound applies to every plant), and ``c_m = 1 rad`` if the run diverged.

The task's cost: the mean of ``c`` over the seeds of each plant, then over the plants the mean
(``robust="mean"``) or the CVaR (mean of the worst ``ceil(alpha N)`` plants).

Gauss-Newton model (:meth:`BatchObjective.model`). ``jax.jacfwd`` pushes all ``P`` tangents
through the closed-loop ``lax.scan`` in one pass and returns the Jacobians ``J`` of the residual
vectors (``(M, T, P)``) at the cost of the gradient alone. With the residuals linearized,
``r(x + d) ~ r + J d``, the model ``m(d)`` = the cost above of the linearized residuals is a
smooth function of ``d`` whose gradient at 0 is the exact gradient and whose Hessian at 0
(``jax.hessian`` of a ``P``-dimensional function, cheap) is the Gauss-Newton Hessian of the
composite cost. Diverged runs contribute the constant 1 rad.

The quantizer's gradient is straight-through (:func:`fricjax.sensor.quantize`), so ``J`` is the
Jacobian of the unquantized surrogate; the optimizer (:mod:`fricjax.tune.optimizer`) only uses
it to propose steps and measures every candidate.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from fricjax.tune.coordinates import unpack
from fricjax.tune.cost import (  # noqa: F401 (public names of fricjax.tune.objective)
    CHATTER_SMOOTH,
    CHATTER_WEIGHT,
    DIVERGED_COST,
    chatter_hinge,
    penalized,
)

from fricjax.controllers.serialize import controller_for
from fricjax.errors import ParameterError, SpecError, message
from fricjax.simulate import _check_inputs, _simulate


class Evaluation(NamedTuple):
    """Forward figures of a batch of ``B`` rows: ``cost (B,)`` [rad], ``rms (B,)`` mean RMS
    over the runs [rad], ``chatter (B,)`` worst chatter over the runs / bound [-], ``diverged
    (B,)`` diverged runs, ``rms_runs (B, M)`` per-run RMS [rad]."""

    cost: Any
    rms: Any
    chatter: Any
    diverged: Any
    rms_runs: Any


class Model(NamedTuple):
    """Gauss-Newton model of a batch of ``B`` rows: ``cost (B,)``, ``grad (B, P)``, ``hess (B,
    P, P)`` plus the forward figures (:class:`Evaluation`'s)."""

    cost: Any
    grad: Any
    hess: Any
    rms: Any
    chatter: Any
    diverged: Any


class BatchObjective(NamedTuple):
    """The compiled objective of a set of tasks (module docstring).

    ``evaluate(X (B, P), task (B,)) -> Evaluation``; ``model(X, task) -> Model``.
    ``n_tasks``, ``n_plants`` (``N``), ``n_seeds`` (``K``) and ``n_params`` (``P``) are its
    sizes. For the single-task callers of the first tuner, ``value(X)`` and
    ``value_and_grad(X)`` return ``(cost, grad, rms, chatter, diverged)`` of task 0 (grad zeros
    for ``value``).
    """

    evaluate: Any
    model: Any
    n_tasks: int
    n_plants: int
    n_seeds: int
    n_params: int
    mode: str = "forward"

    def value(self, X):
        X = jnp.asarray(X, float)
        e = self.evaluate(X, jnp.zeros(X.shape[0], int))
        return (e.cost, jnp.zeros_like(X), e.rms, e.chatter, e.diverged)

    def value_and_grad(self, X):
        X = jnp.asarray(X, float)
        m = self.model(X, jnp.zeros(X.shape[0], int))
        return (m.cost, m.grad, m.rms, m.chatter, m.diverged)


def stack(trees):
    """One pytree whose leaves have a new leading axis (the trees must share structure and
    shapes; raises :class:`SpecError` otherwise)."""
    s0 = jax.tree_util.tree_structure(trees[0])
    for i, t in enumerate(trees[1:], 1):
        if jax.tree_util.tree_structure(t) != s0:
            raise SpecError(
                message(
                    f"task {i}",
                    "the same structure as task 0",
                    str(jax.tree_util.tree_structure(t))[:60],
                    "tune joints with the same controller kind and fuzzy node count together",
                )
            )
    try:
        return jax.tree_util.tree_map(
            lambda *xs: jnp.stack([jnp.asarray(x, float) for x in xs]), *trees
        )
    except ValueError as err:
        raise SpecError(
            message(
                "tasks",
                "gains and joints of equal shapes",
                str(err)[:80],
                "tune joints with the same number of fuzzy nodes together",
            )
        ) from err


def _check_tasks(templates, plants, reference, dt, substeps, seeds, robust, cvar_alpha,
                 chatter_bound):  # fmt: skip
    """``(controller, bounds (n_tasks,) [N m])`` of :func:`make_batch_objective`'s inputs,
    checked before anything is traced (one-line errors naming the input)."""

    if robust not in ("mean", "cvar"):
        raise SpecError(message("robust", "'mean' or 'cvar'", robust, "use 'mean'"))
    if not (0 < cvar_alpha <= 1):
        raise ParameterError(message("cvar_alpha", "a fraction in (0, 1]", cvar_alpha, "e.g. 0.25"))
    if not (isinstance(seeds, int) and seeds >= 1):
        raise ParameterError(message("seeds", "an integer >= 1", seeds, "e.g. --seeds 2"))
    n_tasks = len(templates)
    if n_tasks == 0 or len(plants) != n_tasks:
        raise SpecError(
            message("plants", f"one plant list per task ({n_tasks})", len(plants), "pass both")
        )
    n_plants = len(plants[0])
    if any(len(p) != n_plants for p in plants):
        raise SpecError(
            message(
                "plants",
                f"the same number of plants per task ({n_plants})",
                [len(p) for p in plants],
                "use one --plants N",
            )
        )
    controller = controller_for(templates[0])
    for g in templates[1:]:
        if controller_for(g) is not controller:
            raise SpecError(
                message(
                    "templates",
                    "one controller kind for all tasks",
                    type(g).__name__,
                    "tune different controller kinds in separate runs",
                )
            )
    for ps in plants:  # concrete checks before tracing (the plant sub-step, the reference)
        for j in ps:
            _check_inputs(j, controller, reference, dt, substeps, None)
    bounds = np.broadcast_to(np.asarray(chatter_bound, float), (n_tasks,)).copy()
    if not np.all(bounds > 0):
        raise ParameterError(message("chatter_bound", "> 0 [N m]", bounds.tolist(), "e.g. 2e-3"))
    return controller, bounds


def make_batch_objective(
    templates: Sequence[Any],
    plants: Sequence[Sequence[Any]],
    lay,
    reference,
    *,
    seeds: int = 1,
    key=None,
    t0: float = 0.5,
    chatter_bound: float | Sequence[float],
    effort_weight: float = 0.0,
    robust: str = "mean",
    cvar_alpha: float = 0.25,
    dt: float = 1e-3,
    substeps: int = 10,
) -> BatchObjective:
    """The objective of the module docstring, jitted.

    ``templates``: one gains NamedTuple per task; ``plants``: per task a list of ``N``
    :class:`fricjax.plant.Joint` (the same ``N`` for all); ``lay``: the shared layout;
    ``seeds``: noise seeds ``K`` per plant (seed ``k`` is ``fold_in(key, k)``, the same for
    every task and plant: common random numbers); ``chatter_bound`` [N m] one per task or one
    for all; ``dt`` [s] the control period.
    """

    controller, bounds = _check_tasks(templates, plants, reference, dt, substeps, seeds,
                                      robust, cvar_alpha, chatter_bound)  # fmt: skip
    n_tasks, n_plants = len(templates), len(plants[0])
    K, N = int(seeds), n_plants
    # runs m = plant * K + seed
    jb = stack([stack([p for p in ps for _ in range(K)]) for ps in plants])  # (tasks, M, ...)
    gb = stack(list(templates))
    key = jax.random.PRNGKey(0) if key is None else key
    keys = jnp.stack([jax.random.fold_in(key, k) if K > 1 else key for k in range(K)])
    run_keys = jnp.tile(keys, (N, 1))  # (M, 2)
    ref = jax.tree_util.tree_map(lambda a: jnp.asarray(a, float), reference)
    dist = jnp.zeros_like(ref.t)
    mask = np.asarray(ref.t) >= t0 - 1e-9
    n_e = int(mask.sum())
    mask_c = mask[1:]
    n_c = int(mask_c.sum())
    if n_e < 2 or n_c < 1:
        raise ParameterError(
            message("t0", "a scored window of >= 2 samples", t0, "lower t0 or lengthen the run")
        )
    mask = jnp.asarray(mask)
    mask_c = jnp.asarray(mask_c)
    bounds = jnp.asarray(bounds)
    n_worst = max(1, math.ceil(cvar_alpha * N))
    ew = float(effort_weight)

    def residuals(x, task):
        g = unpack(jax.tree_util.tree_map(lambda a: a[task], gb), lay, x)
        joints = jax.tree_util.tree_map(lambda a: a[task], jb)

        def one(j, k):
            tr = _simulate(j, controller, g, ref, k, dist, float(dt), int(substeps))
            e = jnp.where(mask, tr.q - tr.q_ref, 0.0) / math.sqrt(n_e)
            c = jnp.where(mask_c, jnp.diff(tr.tau_cmd), 0.0) / math.sqrt(n_c)
            u = jnp.where(mask, tr.tau_cmd, 0.0) / math.sqrt(n_e)
            return (e, c, u), tr.status.diverged

        (e, c, u), div = jax.vmap(one)(joints, run_keys)
        return (e, c, u), div

    def combine(e, c, u, div, task):
        rms = jnp.sqrt(jnp.sum(e * e, axis=-1) + 1e-300)
        ch = jnp.sqrt(jnp.sum(c * c, axis=-1) + 1e-300)
        cm = penalized(rms, ch / bounds[task])  # fricjax.tune.cost, the one cost
        if ew:
            cm = cm + ew * jnp.sqrt(jnp.sum(u * u, axis=-1) + 1e-300)
        bad = div | ~jnp.isfinite(cm)
        cm = jnp.where(bad, DIVERGED_COST, cm)
        cp = jnp.mean(cm.reshape(N, K), axis=1)  # mean over seeds per plant
        if robust == "cvar" and N > 1:
            total = jnp.mean(jax.lax.top_k(cp, n_worst)[0])
        else:
            total = jnp.mean(cp)
        return total, (rms, ch / bounds[task], bad)

    def evaluate_one(x, task):
        (e, c, u), div = residuals(x, task)
        total, (rms, chr_, bad) = combine(e, c, u, div, task)
        ok = ~bad
        mean_rms = jnp.sum(jnp.where(ok, rms, 0.0)) / jnp.maximum(jnp.sum(ok), 1)
        return Evaluation(total, mean_rms, jnp.max(chr_), jnp.sum(bad), rms)

    def model_one(x, task):
        # one forward-mode pass: the primal residuals come back as the auxiliary output
        (Je, Jc, Ju), ((e, c, u), div) = jax.jacfwd(
            lambda y: (lambda o: (o[0], o))(residuals(y, task)), has_aux=True
        )(x)
        # Jacobians of diverged runs are frozen garbage: zero them (the run costs a constant).
        z = lambda J: jnp.where(div[:, None, None], 0.0, J)  # noqa: E731
        Je, Jc, Ju = z(Je), z(Jc), z(Ju)

        def m(d):
            return combine(e + Je @ d, c + Jc @ d, u + Ju @ d, div, task)[0]

        d0 = jnp.zeros_like(x)
        total, (rms, chr_, bad) = combine(e, c, u, div, task)
        grad = jax.grad(m)(d0)
        hess = jax.hessian(m)(d0)
        ok = ~bad
        mean_rms = jnp.sum(jnp.where(ok, rms, 0.0)) / jnp.maximum(jnp.sum(ok), 1)
        return Model(total, grad, hess, mean_rms, jnp.max(chr_), jnp.sum(bad))

    ev = jax.jit(jax.vmap(evaluate_one))
    mo = jax.jit(jax.vmap(model_one))
    return BatchObjective(ev, mo, n_tasks, N, K, len(lay.names))
