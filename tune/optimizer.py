"""The search: a certified, batched Gauss-Newton trust-region method over many rows at once.

A *row* is one start of one task (joint); all rows advance together. Per iteration, for every
active row with coordinates ``x``, cost ``c``, gradient ``g`` and Gauss-Newton Hessian ``H``
(:meth:`fricjax.tune.objective.BatchObjective.model`):

1. Candidates on the Levenberg-Marquardt path. ``H = V diag(lam) V^T`` (``eigh``), curvature
   ``|lam|`` (floored at ``1e-10 max |lam|``: a saddle-free model), Newton step ``d_N = -V
   (V^T g / |lam|)``. For the radii ``rho_k = min(expand * Delta, |d_N|) 2^-k``, ``k = 0 ..
   candidates - 1``, the step ``d_k`` of length ``rho_k`` on the path ``d(mu) = -V (V^T g /
   (|lam| + mu))`` (``mu >= 0`` by bisection): from the Newton step down to a short
   steepest-descent step, ``2^(candidates-1)`` times shorter.
2. Every candidate of every row is simulated in *one* vmapped forward call (rows x candidates x
   plants x seeds): on the CPU a batch costs little more than one run (kernel-launch bound).
3. Per row, the candidates whose measured cost is strictly below ``c`` are certified in
   ascending order of cost (the certificate is the expensive part, so only until one passes);
   the first certified one is accepted and ``Delta`` becomes its length. If none decreases the
   cost or none is certified, ``Delta`` becomes a quarter of the shortest radius tried; a row
   whose ``Delta`` falls below ``min_radius`` is done.
   A row that would stop (no model step accepted and ``Delta`` about to fall below
   ``min_radius``) first tries steepest-descent steps of lengths ``2, 1/2, 1/8, ...`` times the
   initial radius (measured in the same call, ``descent``): on a CVaR with an active chatter
   penalty the Gauss-Newton curvature can point every model step uphill. A row whose improving
   candidates were all rejected by the certificate then tries them
   *along the certified set's boundary*: each step ``d`` with the part that would lower the
   certificate's margin ``m`` below ``max(m(x), SLIDE_MARGIN)`` removed, on the margin's
   linearization (its gradient by forward differences, one certificate call per coordinate),
   all measured in one batched call (``tangent``); failing that, the certified point of the
   segment to its best rejected candidate (bisection, ``project``).
4. One ``jacfwd`` model call at the accepted points gives their new ``g, H``. A row whose
   radius falls below ``min_radius`` may start again at ``radius`` (``restarts``): the
   objective is flat at the scale of an encoder count, so a converged trust region does not
   prove a local minimum. Only a row that moved since its last start restarts: at the same
   point with the same model it would measure the same candidates again.

Why this and not a line search on the gradient: the objective is piecewise smooth at the scale
of an encoder count (the quantizer's gradient is straight-through) and has a smoothed but steep
chatter penalty, so a step predicted by any local model may fail; measuring ``candidates``
steps of 128x range in one batched call costs about one simulation, and the accepted radius
adapts to the scale on which the model holds. The curvature makes the steps scale-aware across
``l_i`` (signed, ~1) and the log-gains (a Gauss-Newton model needs no learning rate).

Certificate: any callable ``certify(gains_list) -> ok`` (bool per candidate), ``(ok, margin)``
or a list of objects with ``feasible``/``verified`` (:class:`fricjax.tune.tuner.CertStatus`);
every accepted iterate passed it. A start that fails it is moved by ``certify.restore(x)`` if
the certificate has one (the LMI certificate does), else the run stops with
:class:`fricjax.errors.SolverError`.

Over 500 lines: one algorithm, the certified trust-region search with its checkpoint and
restoration, whose steps (the methods of ``_Search``) share the row state.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np
from fricjax.tune.coordinates import concrete_gains

from fricjax import formats
from fricjax.errors import CheckpointError, ParameterError, SolverError, SpecError, message


class SearchSettings(NamedTuple):
    """Settings of :func:`search` (part of the problem hash except ``steps``)."""

    steps: int = 40  # iterations [-]
    radius: float = 0.5  # initial trust radius in the tuned coordinates [-]
    candidates: int = 8  # radii tried per row and iteration [-]
    expand: float = 4.0  # the largest radius tried is expand x the last accepted one [-]
    min_radius: float = 1e-3  # a row stops when its radius falls below this [-]
    shrink: float = 8.0  # the radius is divided by this after an iteration without a step [-]
    project: int = 4  # bisection steps of the projection onto the certified set (0: none) [-]
    tangent: bool = True  # blocked rows also try their steps along the certified boundary
    restarts: int = 0  # a row that converged and moved starts again at ``radius`` [-]
    subspaces: bool = True  # also the model's steps without / with only each tuned field
    descent: int = 4  # steepest-descent steps (2, 1/2, 1/8, .. x radius) before a row stops [-]


class CertCheck(NamedTuple):
    """Normalized answer of a certificate for ``n`` candidates."""

    ok: np.ndarray  # (n,) bool
    margin: np.ndarray  # (n,) float (nan when the certificate gives none)
    statuses: list  # (n,) raw entries (CertStatus or None)


def _margin(c) -> float:
    """A status's margin: its own ``margin`` if it has one, else ``-lmi_max_eig``."""
    m = getattr(c, "margin", math.nan)
    if math.isfinite(m):
        return float(m)
    return -float(c.lmi_max_eig) if hasattr(c, "lmi_max_eig") else math.nan


def check(certify, gains_list) -> CertCheck:
    """``certify(gains_list)`` normalized to a :class:`CertCheck` (``certify`` None: all ok)."""
    n = len(gains_list)
    if certify is None:
        return CertCheck(np.ones(n, bool), np.full(n, np.nan), [None] * n)
    out = certify(gains_list)
    if isinstance(out, tuple) and len(out) == 2 and not hasattr(out, "_fields"):
        ok, margin = out
        return CertCheck(
            np.asarray(ok, bool).reshape(n), np.asarray(margin, float).reshape(n), [None] * n
        )
    if isinstance(out, list | tuple) and out and hasattr(out[0], "feasible"):
        ok = np.array([bool(c.feasible and c.verified) for c in out])
        margin = np.array([_margin(c) for c in out])
        return CertCheck(ok, margin, list(out))
    ok = np.asarray(out, bool).reshape(n)
    return CertCheck(ok, np.full(n, np.nan), [None] * n)


#: The margin a sliding step aims for when the iterate is closer to the certified set's
#: boundary (the sampled certificate's 1 - spectral radius: 1e-3 is a pole at -1 /s at 1 kHz).
SLIDE_MARGIN = 1e-3


def best_of(objective, Xc, task, rows: int):
    """The row of ``Xc (k, P)`` (certified restoration candidates) of least measured cost
    (``objective.evaluate``'s cost; a non-finite cost never wins), measured in batches of
    ``rows`` (the caller's compiled batch: the last one padded with the first row), so no new
    shape is compiled. The one selection of a restored start, for the trust region and the
    derivative-free methods alike (:func:`fricjax.tune.api.tune`)."""
    Xc = np.atleast_2d(np.asarray(Xc, float))
    if len(Xc) == 1:
        return Xc[0]
    rows = max(int(rows), 1)
    costs = []
    for lo in range(0, len(Xc), rows):
        B = Xc[lo : lo + rows]
        pad = np.concatenate([B, np.repeat(B[:1], rows - len(B), axis=0)])
        c = np.asarray(objective.evaluate(jnp.asarray(pad), jnp.full(rows, task))[0])[: len(B)]
        costs.append(c)
    c = np.concatenate(costs)
    return Xc[int(np.argmin(np.where(np.isfinite(c), c, np.inf)))]


def _margin_gradient(certify, gains_of, x, h: float = 1e-4):
    """``(d margin / dx (P,), margin, certificate calls)`` of the certificate's margin at ``x``
    by forward differences of step ``h``; the gradient None if it gives no finite margin."""
    if certify is None:
        return None, math.nan, 0
    X = np.concatenate([x[None], x[None] + h * np.eye(x.size)])
    m = check(certify, [gains_of(xi) for xi in X]).margin
    if not np.all(np.isfinite(m)):
        return None, math.nan, len(X)
    g = (m[1:] - m[0]) / h
    return (g if np.any(g) else None), float(m[0]), len(X)


def lm_steps(g, H, rho_max_factor, radius, k: int) -> tuple[np.ndarray, np.ndarray]:
    """``k`` steps on the Levenberg-Marquardt path of one row (module docstring, point 1):
    ``(steps (k, P), radii (k,))``."""
    g = np.asarray(g, float)
    H = 0.5 * (np.asarray(H, float) + np.asarray(H, float).T)
    if not (np.all(np.isfinite(g)) and np.all(np.isfinite(H))) or not np.any(g):
        return np.zeros((k, g.size)), np.zeros(k)
    lam, V = np.linalg.eigh(H)
    lam = np.abs(lam)
    lam = np.maximum(lam, 1e-10 * max(float(lam.max()), 1e-300))
    gt = V.T @ g
    dN = float(np.linalg.norm(gt / lam))
    rho0 = min(rho_max_factor * radius, dN)
    radii = rho0 * 2.0 ** -np.arange(k)
    steps = np.zeros((k, g.size))
    gn = float(np.linalg.norm(g))
    for i, rho in enumerate(radii):
        if rho >= dN * (1 - 1e-12):
            mu = 0.0
        else:  # |gt / (lam + mu)| = rho, decreasing in mu; |.| <= |g| / mu
            lo, hi = 0.0, gn / rho
            for _ in range(100):
                mid = 0.5 * (lo + hi)
                if np.linalg.norm(gt / (lam + mid)) > rho:
                    lo = mid
                else:
                    hi = mid
                if hi - lo <= 1e-13 * hi:
                    break
            mu = hi
        steps[i] = -V @ (gt / (lam + mu))
    return steps, radii


def candidates_per_row(st: SearchSettings, lay) -> int:
    """Candidates one row measures per iteration: the LM path, the subspace steps and the
    steepest-descent steps (the compiled batch is rows x this)."""
    return st.candidates + (len(subspace_groups(lay)) if st.subspaces else 0) + st.descent


def subspace_groups(lay) -> list[np.ndarray]:
    """Coordinate subsets for the subspace candidates: per tuned field, all coordinates but
    that field's and (for fields of several entries, or when there are > 2 fields) only that
    field's; each subset non-empty and not the whole set."""
    P = len(lay.names)
    out = []
    for lo, hi, _ in lay.slots:
        inside = np.arange(lo, hi)
        outside = np.setdiff1d(np.arange(P), inside)
        for S in (outside, inside):
            if 0 < S.size < P and not any(np.array_equal(S, T) for T in out):
                out.append(S)
    return out


class SearchResult(NamedTuple):
    """Per row: final ``x (R, P)``, ``cost (R,)``, ``rms (R,)``; initial ``cost0``, ``rms0``;
    ``history`` (every accepted iterate of every row, and the starts as iteration 0);
    counters; ``stopped`` (why); ``notes``."""

    x: np.ndarray
    cost: np.ndarray
    rms: np.ndarray
    cost0: np.ndarray
    rms0: np.ndarray
    history: list
    n_runs: int  # forward simulation runs (candidates x plants x seeds)
    n_model_runs: int  # runs with their P tangents (jacfwd)
    n_cert: int  # certificate checks
    stopped: str
    notes: list
    seconds: float


def search(
    objective,
    templates,
    lay,
    x_starts,
    tasks,
    *,
    certify=None,
    settings: SearchSettings | None = None,
    problem_id: str = "",
    checkpoint: str | Path | None = None,
    resume: bool = False,
    progress=None,
    stop_after: int | None = None,
    restore_infeasible: bool = True,
    stop=None,
) -> SearchResult:
    """The search of the module docstring from the rows ``x_starts (R, P)`` of tasks ``tasks
    (R,)``. ``certify``: None, one certificate for all tasks, or a list, one per task.
    ``checkpoint``/``resume``: the state after each iteration is written atomically as JSON
    with ``problem_id``; resuming continues bit for bit (a checkpoint of another problem is
    refused). ``stop_after``: return after that many iterations of this call; ``stop``: a
    function called after every iteration, returning True to stop (e.g. a wall-time budget).
    """
    st = SearchSettings() if settings is None else settings
    _check_settings(st)
    X = np.array(x_starts, dtype=float, ndmin=2)
    R, P = X.shape
    tasks = np.asarray(tasks, int).reshape(R)
    if P != len(lay.names):
        raise SpecError(message("x_starts", f"(R, {len(lay.names)})", X.shape, "use pack()"))
    certs = list(certify) if isinstance(certify, list | tuple) else [certify] * len(templates)
    ck = Path(checkpoint) if checkpoint is not None else None
    state = _read_checkpoint(ck, problem_id) if resume else None
    s = _Search(objective, templates, lay, tasks, certs, st, ck)
    if state is None:
        state = s.initial_state(X, problem_id, restore_infeasible)
    s.load(state)
    calls = 0
    while state["iteration"] < st.steps and not np.all(s.done):
        s.iteration(state)
        if progress is not None:
            progress.update(1)
            progress.set_postfix(cost=f"{float(np.min(s.cost)):.4g}", acc=int(s.accepted.sum()))
        calls += 1
        if (stop_after is not None and calls >= stop_after) or (stop is not None and stop()):
            break
    return s.result(state)


def _check_settings(st: SearchSettings) -> None:
    if not (isinstance(st.steps, int) and st.steps >= 0):
        raise ParameterError(message("steps", "an integer >= 0", st.steps, "e.g. --steps 40"))
    if not (isinstance(st.candidates, int) and st.candidates >= 1):
        raise ParameterError(message("candidates", "an integer >= 1", st.candidates, "e.g. 8"))
    if not (st.radius > 0 and st.min_radius > 0 and st.expand >= 1):
        raise ParameterError(
            message("radius", "radius > 0, min_radius > 0, expand >= 1", tuple(st[1:]), "e.g. 0.5")
        )


def _read_checkpoint(ck: Path | None, problem_id: str) -> dict:
    """The state of a checkpoint of this problem (``--resume``)."""

    if ck is None or not ck.exists():
        raise CheckpointError(
            message(
                "--resume",
                "an existing checkpoint file",
                str(ck),
                "run without --resume first, or pass --checkpoint PATH",
            )
        )
    state = formats.read("checkpoint", ck)  # CheckpointError naming the defect
    if state["problem"] != problem_id:
        raise CheckpointError(
            message(
                "checkpoint",
                f"a checkpoint of this problem (hash {problem_id[:12]})",
                f"hash {str(state.get('problem'))[:12]} from {ck}",
                "the settings, joint, start or trajectory differ: rerun without --resume "
                "or with the original settings",
            )
        )
    return state


class _Search:
    """The row state of one :func:`search` and its steps (module docstring, points 1 to 4)."""

    def __init__(self, objective, templates, lay, tasks, certs, st, ck):
        self.objective, self.templates, self.lay, self.tasks = objective, templates, lay, tasks
        self.certs, self.st, self.ck = certs, st, ck
        self.R = len(tasks)
        self.start_idx = np.array([int(np.sum(tasks[:r] == tasks[r])) for r in range(self.R)])
        self.gammas = [None if c is None else getattr(c, "gamma", None) for c in certs]
        self.M = objective.n_plants * objective.n_seeds
        self.tj = jnp.asarray(tasks)
        self.groups = subspace_groups(lay) if st.subspaces else []
        self.K0 = st.candidates
        self.K = candidates_per_row(st, lay)  # the compiled batch is rows x K
        self.K1 = self.K0 + len(self.groups)  # the steepest-descent steps follow

    def gains_of(self, x, t):
        return concrete_gains(self.templates[t], self.lay, x)

    def check_row(self, r, x) -> CertCheck:
        return check(self.certs[self.tasks[r]], [self.gains_of(x, self.tasks[r])])

    def model(self, Xm):
        m = self.objective.model(jnp.asarray(Xm), self.tj)
        return [np.asarray(a) for a in m]

    def evaluate(self, C):
        ev = self.objective.evaluate(jnp.asarray(C), jnp.asarray(np.repeat(self.tasks, self.K)))
        return [np.asarray(a) for a in ev[:4]]

    def entry(self, it, r, rho, figs, ok, margin, st, x, runs, secs) -> dict:
        """The history entry of row ``r`` at iteration ``it``: ``figs = (cost, rms, chatter /
        bound, diverged runs)``, the certificate's verdict ``ok``, ``margin`` and status."""
        cost, rms, ch, div = figs
        return {
            "simulations": int(runs),  # cumulative forward runs when this iterate was accepted
            "time_s": float(secs),  # cumulative wall time of the search [s]
            "iteration": int(it),
            "row": int(r),
            "task": int(self.tasks[r]),
            "start": int(self.start_idx[r]),
            "step": float(rho),
            "cost": float(cost),
            "rms": float(rms),
            "chatter": float(ch),  # worst chatter / bound over the runs
            "diverged_plants": int(div),
            "certified": bool(ok),
            "margin": None if margin is None or not math.isfinite(margin) else float(margin),
            "gamma": self.gammas[self.tasks[r]],
            "feasible": bool(ok) if st is None else bool(st.feasible),
            "verified": bool(ok) if st is None else bool(st.verified),
            "lmi_status": None if st is None else st.status,
            "x": [float(v) for v in x],
        }

    # ---------------------------------------------------------------- the starts
    def certified_start(self, r, x, restore_infeasible, notes):
        """``(x, CertCheck, certificate calls)`` of row ``r``'s start, restored if needed."""
        cert = self.certs[self.tasks[r]]
        cc = self.check_row(r, x)
        n_cert = 1 if cert is not None else 0
        if cc.ok[0]:
            return x, cc, n_cert
        why = f"start {self.start_idx[r]} of task {self.tasks[r]} is outside the certified set"
        if cc.statuses[0] is not None and hasattr(cc.statuses[0], "max_real"):
            why += (
                f" ({cc.statuses[0].status}; max Re eig of the closed-loop vertices "
                f"{cc.statuses[0].max_real:.4g} 1/s)"
            )
        rest = getattr(cert, "restore", None)
        if not restore_infeasible or rest is None:
            raise SolverError(
                message(
                    "start",
                    "gains that pass the certificate",
                    why,
                    "start from certified gains"
                    + ("" if rest is None else " or allow restoration"),
                )
            )
        xr, k, stat, reason = rest(x)
        if xr is None:
            raise SolverError(
                message("start", "a certified start", why, f"restoration failed: {reason}")
            )
        xr = best_of(self.objective, np.atleast_2d(xr), self.tasks[r], self.R * self.K)
        notes.append(
            f"{why}: moved to a certified point ({k} restoration steps, "
            f"|dx| = {float(np.linalg.norm(xr - x)):.3g}, changes "
            + ", ".join(
                f"{n} {a:.4g}->{b:.4g}"
                for n, a, b in zip(self.lay.names, x, xr)
                if abs(a - b) > 1e-9
            )
            + ")"
        )
        cc = self.check_row(r, xr)
        if not cc.ok[0]:
            raise SolverError(
                message("start", "a certified start", why, "restored point not certified")
            )
        return xr, cc, n_cert + 1

    def initial_state(self, X, problem_id, restore_infeasible) -> dict:
        """The state before the first iteration: every start certified (or restored) and
        modelled; written to the checkpoint."""

        t_start = time.perf_counter()
        notes, n_cert, ccs = [], 0, []
        for r in range(self.R):
            X[r], cc, k = self.certified_start(r, X[r], restore_infeasible, notes)
            n_cert += k
            ccs.append(cc)
        cost, grad, hess, rms, chat, div = self.model(X)
        _check_grad(grad, self.lay, 0)
        secs = time.perf_counter() - t_start
        history = [
            self.entry(
                0,
                r,
                0.0,
                (cost[r], rms[r], chat[r], div[r]),
                ccs[r].ok[0],
                ccs[r].margin[0],
                ccs[r].statuses[0],
                X[r],
                0,
                secs,
            )  # fmt: skip
            for r in range(self.R)
        ]
        R, st = self.R, self.st
        state = {
            "problem": problem_id, "iteration": 0, "x": X.tolist(), "cost": cost.tolist(),
            "grad": grad.tolist(), "hess": hess.tolist(), "rms": rms.tolist(),
            "radius": [float(st.radius)] * R, "done": [False] * R,
            "restarts": [int(st.restarts)] * R, "moved": [False] * R, "history": history,
            "cost_initial": cost.tolist(), "rms_initial": rms.tolist(), "notes": notes,
            "runs": 0, "model_runs": R * self.M, "cert": n_cert, "seconds": secs,
        }  # fmt: skip
        if self.ck is not None:
            formats.write("checkpoint", self.ck, state)
        return state

    def load(self, state: dict) -> None:
        """The row state from a state dict (fresh or a checkpoint's)."""
        R = self.R
        self.X = np.array(state["x"], float)
        self.cost = np.array(state["cost"], float)
        self.grad = np.array(state["grad"], float)
        self.hess = np.array(state["hess"], float)
        self.rms = np.array(state["rms"], float)
        self.radius = np.array(state["radius"], float)
        self.done = np.array(state["done"], bool)
        self.restarts = np.array(state.get("restarts", [0] * R), int)
        self.moved = np.array(state.get("moved", [True] * R), bool)  # since its last start
        self.history = state["history"]
        self.n_runs, self.n_model, self.n_cert = state["runs"], state["model_runs"], state["cert"]
        self.sec0 = float(state["seconds"])
        self.t_start = time.perf_counter()
        self.accepted = np.zeros(R, bool)

    # ---------------------------------------------------------------- one iteration
    def iteration(self, state: dict) -> None:
        """Points 1 to 4 of the module docstring for every active row; updates ``state``
        (and the checkpoint)."""
        it = state["iteration"] + 1
        C, radii = self.propose()
        evals = self.evaluate(C)
        self.n_runs += int(np.sum(~self.done)) * self.K * self.M
        self.accepted = np.zeros(self.R, bool)
        blocked = self.take_measured(it, C, radii, evals)
        self.slide(it, C, [r for r in blocked if self.st.tangent and not self.accepted[r]])
        self.project(it, blocked)
        self.shrink(radii)
        if np.any(self.accepted):
            m = self.model(self.X)
            self.n_model += self.R * self.M
            _check_grad(m[1][self.accepted], self.lay, it)
            for a, new in ((self.grad, m[1]), (self.hess, m[2])):
                a[self.accepted] = new[self.accepted]
            # the model's cost at x is the evaluated cost (same function, same inputs)
        self.save(state, it)

    def propose(self):
        """``(C (R K, P), radii (R, K))``: each active row's LM-path, subspace and
        steepest-descent candidates (done rows evaluate x itself: a fixed batch shape)."""
        st, K, K0, K1 = self.st, self.K, self.K0, self.K1
        C = np.repeat(self.X, K, axis=0)
        radii = np.zeros((self.R, K))
        for r in np.flatnonzero(~self.done):
            g, H = self.grad[r], self.hess[r]
            d, radii[r, :K0] = lm_steps(g, H, st.expand, self.radius[r], K0)
            C[r * K : r * K + K0] += d
            for k, S in enumerate(self.groups):  # the same model on a coordinate subspace
                ds, rs = lm_steps(g[S], H[np.ix_(S, S)], 1.0, self.radius[r], 1)
                C[r * K + K0 + k, S] += ds[0]
                radii[r, K0 + k] = rs[0]
            gn = float(np.linalg.norm(g))
            if gn > 0 and np.all(np.isfinite(g)):  # the model's curvature can mislead:
                for j in range(st.descent):  # the plain gradient at the initial radius's scale
                    rho = 2.0 * st.radius * 4.0**-j
                    C[r * K + K1 + j] -= rho * g / gn
                    radii[r, K1 + j] = rho
        return C, radii

    def accept(self, it, r, x, figs, cc) -> None:
        """Row ``r`` moves to the certified ``x`` with ``figs = (cost, rms, chatter,
        diverged)``; the history records it (``radius[r]`` is the caller's)."""
        self.accepted[r] = self.moved[r] = True
        self.X[r], self.cost[r], self.rms[r] = x, figs[0], figs[1]
        secs = self.sec0 + time.perf_counter() - self.t_start
        self.history.append(self.entry(it, r, self.radius[r], figs, True, cc.margin[0],
                                       cc.statuses[0], x, self.n_runs, secs))  # fmt: skip

    def take_measured(self, it, C, radii, evals) -> dict:
        """Per active row, the measured candidates that lower its cost, certified in ascending
        order of cost until one passes (point 3); returns ``{row: best rejected candidate}``."""
        c_c, r_c, ch_c, dv_c = evals
        st, K, K0, K1 = self.st, self.K, self.K0, self.K1
        blocked = {}
        for r in np.flatnonzero(~self.done):
            sl = slice(r * K, (r + 1) * K)
            # the model's steps by measured cost; the steepest-descent steps only for a row that
            # would otherwise stop (its radius shrunk below min_radius): the model's path is
            # followed while it works
            last = min(self.radius[r], radii[r, 0] or self.radius[r]) / st.shrink < st.min_radius
            grps = (np.arange(K1), np.arange(K1, K)) if last else (np.arange(K1),)
            order = [i for g in grps for i in g[np.argsort(c_c[sl][g], kind="stable")]]
            rho_fail = math.inf  # shortest rejected step on the LM path
            for i in order:
                if not (np.isfinite(c_c[sl][i]) and c_c[sl][i] < self.cost[r] and radii[r, i] > 0):
                    continue
                if i < K0 and radii[r, i] >= rho_fail:
                    continue  # a longer step on the same path as a rejected one: not checked
                cc = self.check_row(r, C[sl][i])
                self.n_cert += 1 if self.certs[self.tasks[r]] is not None else 0
                if not cc.ok[0]:
                    blocked.setdefault(r, C[sl][i])
                    if i < K0:
                        rho_fail = min(rho_fail, radii[r, i])
                if cc.ok[0]:
                    self.radius[r] = radii[r, i]
                    figs = (c_c[sl][i], r_c[sl][i], ch_c[sl][i], dv_c[sl][i])
                    self.accept(it, r, C[sl][i], figs, cc)
                    break
        return blocked

    def slide(self, it, C, rows) -> None:
        """Sliding along the certified set's boundary: each blocked row tries its LM steps with
        the component that lowers the certificate's margin removed (the margin's gradient by
        forward differences: one certificate call per coordinate), all measured in one
        batched call and certified as in :meth:`take_measured`."""
        K, K0 = self.K, self.K0
        slide = {}
        for r in rows:
            t = self.tasks[r]
            gm, m0, k = _margin_gradient(
                self.certs[t], lambda x, t=t: self.gains_of(x, t), self.X[r]
            )
            self.n_cert += k
            if gm is not None:  # linearized margin at x + d at least max(m0, SLIDE_MARGIN)
                d = C[r * K : r * K + K0] - self.X[r]
                short = np.maximum(max(m0, SLIDE_MARGIN) - m0 - d @ gm, 0.0)
                slide[r] = self.X[r] + d + short[:, None] * gm / (gm @ gm)
        if not slide:
            return
        Ct = np.repeat(self.X, K, axis=0)
        for r, xs in slide.items():
            Ct[r * K : r * K + K0] = xs
        ct, rt, cht, dvt = self.evaluate(Ct)
        self.n_runs += len(slide) * K0 * self.M
        for r in slide:
            sl = slice(r * K, r * K + K0)
            for i in np.argsort(ct[sl], kind="stable"):
                if not (np.isfinite(ct[sl][i]) and ct[sl][i] < self.cost[r]):
                    break
                cc = self.check_row(r, Ct[sl][i])
                self.n_cert += 1
                if cc.ok[0]:
                    self.radius[r] = float(np.linalg.norm(Ct[sl][i] - self.X[r])) or self.radius[r]
                    self.accept(
                        it, r, Ct[sl][i], (ct[sl][i], rt[sl][i], cht[sl][i], dvt[sl][i]), cc
                    )
                    break

    def project(self, it, blocked: dict) -> None:
        """Projection onto the certified set: a row whose improving candidates were all
        rejected moves to the certified point of the segment from x to its best rejected
        candidate, found by bisection (x itself is certified)."""
        proj = {}
        for r in blocked:
            if self.accepted[r] or self.st.project <= 0:
                continue
            lo, hi = 0.0, 1.0
            for _ in range(self.st.project):
                mid = 0.5 * (lo + hi)
                xm = self.X[r] + mid * (blocked[r] - self.X[r])
                self.n_cert += 1
                if self.check_row(r, xm).ok[0]:
                    lo = mid
                else:
                    hi = mid
            if lo > 0:
                proj[r] = (self.X[r] + lo * (blocked[r] - self.X[r]), lo)
        if not proj:
            return
        K = self.K
        Cp = np.repeat(self.X, K, axis=0)  # the compiled batch shape; only row starts used
        for r, (xp, _) in proj.items():
            Cp[r * K] = xp
        cp, rp, chp, dvp = (a[::K] for a in self.evaluate(Cp))
        self.n_runs += len(proj) * self.M
        for r, (xp, lo) in proj.items():
            if np.isfinite(cp[r]) and cp[r] < self.cost[r]:
                cc = self.check_row(r, xp)
                self.n_cert += 1
                if not cc.ok[0]:
                    continue
                self.radius[r] = (
                    lo * float(np.linalg.norm(blocked[r] - self.X[r])) or self.radius[r]
                )
                self.accept(it, r, xp, (cp[r], rp[r], chp[r], dvp[r]), cc)

    def shrink(self, radii) -> None:
        """A row without a step shrinks its radius; below ``min_radius`` it is done (or, if it
        moved since its last start, starts again at ``radius``: the objective is flat at the
        count's scale)."""
        st = self.st
        for r in np.flatnonzero(~self.done):
            if not self.accepted[r]:
                self.radius[r] = min(self.radius[r], radii[r, 0] or self.radius[r]) / st.shrink
                self.done[r] = self.radius[r] < st.min_radius
                if self.done[r] and self.restarts[r] > 0 and self.moved[r]:
                    self.restarts[r] -= 1
                    self.radius[r], self.done[r], self.moved[r] = st.radius, False, False

    def save(self, state: dict, it: int) -> None:
        state.update(
            iteration=it, x=self.X.tolist(), cost=self.cost.tolist(), grad=self.grad.tolist(),
            hess=self.hess.tolist(), rms=self.rms.tolist(), radius=self.radius.tolist(),
            done=self.done.tolist(), restarts=self.restarts.tolist(), moved=self.moved.tolist(),
            history=self.history,
            runs=self.n_runs, model_runs=self.n_model, cert=self.n_cert,
            seconds=self.sec0 + time.perf_counter() - self.t_start,
        )  # fmt: skip
        if self.ck is not None:
            formats.write("checkpoint", self.ck, state)

    def result(self, state: dict) -> SearchResult:
        finished = state["iteration"] >= self.st.steps or bool(np.all(self.done))
        stopped = (
            "steps reached"
            if state["iteration"] >= self.st.steps
            else "converged: no certified decrease down to the minimum trust radius"
            if finished
            else "interrupted"
        )
        return SearchResult(
            self.X, self.cost, self.rms, np.array(state["cost_initial"]),
            np.array(state["rms_initial"]), self.history, int(self.n_runs), int(self.n_model),
            int(self.n_cert), stopped, list(state["notes"]), float(state["seconds"]),
        )  # fmt: skip


def _check_grad(grad, lay, it: int) -> None:
    bad = ~np.isfinite(np.asarray(grad))
    if np.any(bad):
        s, p = np.argwhere(bad)[0]
        raise ParameterError(
            message(
                f"gradient at step {it}",
                "finite values",
                f"{grad[s, p]} for parameter {lay.names[p]} (start {s})",
                "the simulation is not differentiable there: change the start or the fields",
            )
        )
