"""The faster forms of identify's steps (issue 28 item 2) against the plain computations they
replace: the numpy Butterworth filter against scipy.signal (and an extended-precision run of
the same recurrence), the batched cross-validation folds against one fit per fold, the
projected Stribeck-shape grid against a least-squares fit per shape, the padded compiled
simulation and sigma0 search against the unpadded ones. Speed itself is measured in
benchmarks/bench_cli.py (``--identify``), not here."""

import numpy as np
import pytest
from fricjax.identify import filters
from fricjax.identify.dynamic import bucket, fit_sigma0, simulate_fuzzy, simulate_fuzzy_np
from fricjax.identify.inertia import (
    _best_shape,
    _design,
    _fit,
    _fit_subsets,
    _noise_diag,
    _Rows,
)
from scipy import signal


@pytest.mark.parametrize("order", [2, 4, 6])
@pytest.mark.parametrize("wn", [0.001, 0.01, 0.1, 0.4, 0.8])
def test_butter_sos_and_sosfiltfilt_match_scipy(order, wn):
    rng = np.random.default_rng(order)
    x = np.cumsum(rng.standard_normal(3000)) + 0.1 * rng.standard_normal(3000)
    ref = signal.butter(order, wn, output="sos")
    sos = filters.butter_sos(order, wn)
    np.testing.assert_allclose(sos, ref, rtol=1e-13, atol=1e-300)
    pad = min(len(x) - 1, 3 * (2 * len(ref) + 1) * 10)
    y_ref = signal.sosfiltfilt(ref, x, padlen=pad)
    y = filters.sosfiltfilt(sos, x, pad)
    # scipy's own rounding at wn = 0.001 is ~2e-12 (see the extended-precision test)
    assert np.max(np.abs(y - y_ref)) <= 1e-11 * np.max(np.abs(y_ref))


def test_sosfilt_against_extended_precision():
    """The forward substitution against the transposed direct form II run in long double:
    at a cutoff of 0.001 x Nyquist (poles 0.998 from the origin) within 1e-12 relative."""
    rng = np.random.default_rng(1)
    x = np.cumsum(rng.standard_normal(1500))
    sos = filters.butter_sos(4, 0.001)
    zi = filters._section_zi(sos)
    np.testing.assert_allclose(zi, signal.sosfilt_zi(sos), rtol=1e-12)
    L = np.longdouble
    y = x.astype(L)
    for (b0, b1, b2, _, a1, a2), z in zip(sos.astype(L), (zi * x[0]).astype(L)):
        out = np.empty_like(y)
        z0, z1 = z
        for n, xn in enumerate(y):
            yn = b0 * xn + z0
            z0, z1 = b1 * xn - a1 * yn + z1, b2 * xn - a2 * yn
            out[n] = yn
        y = out
    got = filters.sosfilt(sos, x, zi * x[0])
    assert float(np.max(np.abs(got - y))) <= 1e-12 * float(np.max(np.abs(y)))


def test_detrend_and_welch_match_scipy():
    rng = np.random.default_rng(2)
    v = np.sin(np.arange(9000) * 0.01) + 0.01 * np.arange(9000) + rng.standard_normal(9000)
    np.testing.assert_allclose(
        filters.detrend_linear(v), signal.detrend(v), rtol=0, atol=1e-12 * np.abs(v).max()
    )
    for n in (4096, 3001):
        f_ref, p_ref = signal.welch(v, fs=1000.0, nperseg=n)
        f, p = filters.welch(v, 1000.0, n)
        np.testing.assert_allclose(f, f_ref, rtol=1e-15)
        np.testing.assert_allclose(p, p_ref, rtol=0, atol=1e-13 * p_ref.max())


def _rows(n=1500, seed=3):
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 1e-3
    v = 0.3 * np.sin(2 * np.pi * 0.7 * t) + 0.05 * np.sign(np.sin(2 * np.pi * 0.2 * t))
    qdd = np.gradient(v, 1e-3)
    tau = 0.02 * qdd + 0.1 * v + 0.3 * np.sign(v) + 0.05 + 0.01 * rng.standard_normal(n)
    tau[::97] += 1.0  # spikes: the Huber weights matter
    e = np.exp(-((np.abs(v) / 0.04) ** 2))
    tau += 0.1 * np.sign(v) * e
    return _Rows(np.arange(n), qdd, v, tau, 1e-8, 1e-4, 10.0, np.cumsum(v) * 1e-3)


def test_fit_subsets_equals_one_fit_per_fold():
    r = _rows()
    X = _design(r, "stribeck", (0.04, 2.0))
    nd = _noise_diag(r, X.shape[1])
    block = np.arange(len(r.v)) * 5 // len(r.v)
    masks = [block != f for f in range(5)] + [np.ones(len(r.v), bool)]
    th, w = _fit_subsets(X, r.tau, masks, nd)
    for m, th_f, w_f in zip(masks, th, w):
        th_ref, w_ref = _fit(X[m], r.tau[m], nd)
        np.testing.assert_allclose(th_f, th_ref, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(w_f[m], w_ref, rtol=1e-9, atol=1e-12)
        assert np.all(w_f[~m] == 0)


@pytest.mark.parametrize("n", [1, 2, 7, 1000, 1001])
def test_robust_scale_and_huber_weights_equal_the_numpy_median_forms(n):
    from fricjax.identify.prepare import HUBER_K, huber_from_scale, huber_weights, robust_scale

    rng = np.random.default_rng(n)
    res = rng.standard_cauchy(n)
    res[:: max(1, n // 5)] = 0.0  # zeros: a = 0, weight 1
    keep = res.copy()
    s_ref = 1.4826 * np.median(np.abs(res - np.median(res))) + 1e-300
    assert robust_scale(res) == s_ref  # the same order statistics, bit for bit
    a = np.abs(res) / (HUBER_K * s_ref)
    w_ref = np.where(a <= 1.0, 1.0, 1.0 / np.maximum(a, 1e-300))
    np.testing.assert_array_equal(huber_weights(res), w_ref)
    np.testing.assert_array_equal(huber_from_scale(res[None], np.array([[s_ref]]))[0], w_ref)
    np.testing.assert_array_equal(res, keep)  # the input is not partitioned in place
    res[0] = np.nan
    assert np.isnan(robust_scale(res)) and np.isnan(
        1.4826 * np.median(np.abs(res - np.median(res)))
    )
    assert np.isnan(robust_scale(np.zeros(0)))  # np.median of nothing is NaN too


def test_best_shape_equals_least_squares_per_shape():
    r = _rows(seed=4)
    av = np.abs(r.v)
    lo, hi = np.percentile(av, 1), np.percentile(av, 99)
    best = None
    for vs in np.geomspace(max(lo / 3, 1e-9), hi, 15):
        for delta in (0.5, 1.0, 2.0):
            X = _design(r, "stribeck", (vs, delta))
            th = np.linalg.lstsq(X, r.tau, rcond=None)[0]
            c = float(np.sum((X @ th - r.tau) ** 2))
            if best is None or c < best[0]:
                best = (c, (vs, delta))
    vs, delta = _best_shape(r)
    assert delta == best[1][1]
    assert vs == pytest.approx(best[1][0], rel=1e-12)


def test_bucket_pads_at_most_a_quarter():
    for n in (1, 64, 65, 1000, 24841, 67901, 2**20 + 1):
        b = bucket(n)
        assert b >= n and (n <= 64 or b <= 1.25 * n + 1)


def test_padded_simulation_and_sigma0_search_match_unpadded():
    from fricjax.fuzzy import FuzzyParams, Triangular

    nodes = np.array([-0.5, -0.05, 0.0, 0.05, 0.5])
    lev = np.array([0.3, 0.4, 1.0, 0.4, 0.3])
    s0 = 2e3
    alpha = np.where(nodes != 0, -s0 * np.abs(nodes) / lev, 0.0)
    p = FuzzyParams(nodes, alpha, s0, 0.05, Triangular())
    t = np.arange(3001) * 1e-3
    v = 0.02 * np.sin(2 * np.pi * 0.5 * t)
    ref = np.asarray(simulate_fuzzy(p, v, 1e-3, 0.01))
    np.testing.assert_allclose(simulate_fuzzy_np(p, v, 1e-3, 0.01), ref, rtol=0, atol=1e-12)
    # sigma0 search: its curve at every sigma0 equals the direct simulation's RMS error
    wins = [(400, 700), (1400, 1800), (2400, 2650)]
    y = ref
    s, err, curve = fit_sigma0(nodes, lev, 0.05, v, 1e-3, y, wins)
    for sk, ek in curve[::17] + [(s, err)]:
        ak = np.where(nodes != 0, -sk * np.abs(nodes) / lev, 0.0)
        pk = FuzzyParams(nodes, ak, sk, 0.05, Triangular())
        se, m = 0.0, 0
        for a, b in wins:
            z0 = np.clip((y[a] - 0.05 * v[a]) / sk, -lev.max() / sk, lev.max() / sk)
            f = np.asarray(simulate_fuzzy(pk, v[a:b], 1e-3, z0))
            se += float(np.sum((f - y[a:b]) ** 2))
            m += b - a
        assert ek == pytest.approx(np.sqrt(se / m), rel=1e-9, abs=1e-15)
    assert s == pytest.approx(s0, rel=0.05)


@pytest.mark.parametrize("fit_bias", [True, False])
def test_static_grid_equals_least_squares_per_shape(fit_bias):
    from fricjax.identify.static import Rows, _grid_best, _linear_design

    r = _rows(seed=5)
    rng = np.random.default_rng(5)
    rows = Rows(r.qdd, r.v, r.tau, rng.uniform(0.5, 2.0, len(r.v)))
    sw = np.sqrt(rows.w)
    y = rows.tau if fit_bias else rows.tau - 0.05
    av = np.abs(rows.v)
    grid_vs = np.geomspace(np.percentile(av, 1) / 3, np.percentile(av, 99), 25)
    grid_d = (0.5, 1.0, 1.5, 2.0, 3.0)
    best = None
    for vs in grid_vs:
        for delta in grid_d:
            X = _linear_design(rows, vs, delta, fit_bias, True)
            th = np.linalg.lstsq(X * sw[:, None], y * sw, rcond=None)[0]
            c = float(np.sum(((X @ th - y) * sw) ** 2))
            if best is None or c < best[0]:
                best = (c, vs, delta)
    vs, delta = _grid_best(rows, fit_bias, grid_vs, grid_d, y, sw)
    assert (vs, delta) == (best[1], best[2])


_TRACES = []


def _traced_fn(x, y, n):  # records each trace (a Python side effect runs only when traced)
    import jax.numpy as jnp

    _TRACES.append(n)
    return jnp.sin(x) * n + y, jnp.cumsum(x)


def test_traced_once_keeps_the_traced_program_and_computes_what_jit_does(tmp_path, monkeypatch):
    import jax
    from fricjax.identify import _programs

    monkeypatch.setattr(_programs, "_folder", lambda: tmp_path)
    x, y = np.linspace(0.0, 1.0, 7), np.float64(0.3)
    ref = jax.jit(_traced_fn, static_argnames="n")(x, y, 3)
    _TRACES.clear()
    out = _programs.traced_once(static_argnames="n")(_traced_fn)(x, y, 3)
    assert _TRACES == [3] and len(list(tmp_path.glob("*.jaxexport"))) == 1
    for a, b in zip(out, ref):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    # a new process (a new wrapper: nothing in memory) loads the program instead of tracing it
    again = _programs.traced_once(static_argnames="n")(_traced_fn)
    out2 = again(x, y, 3)
    assert _TRACES == [3]
    for a, b in zip(out2, ref):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    # another static value or shape is another program
    again(x, y, 4)
    again(np.zeros(5), y, 3)
    assert _TRACES == [3, 4, 3] and len(list(tmp_path.glob("*.jaxexport"))) == 3
    # an unreadable entry is traced again and rewritten, with the same result
    for p in tmp_path.glob("*.jaxexport"):
        p.write_bytes(b"not a program")
    out3 = _programs.traced_once(static_argnames="n")(_traced_fn)(x, y, 3)
    assert _TRACES == [3, 4, 3, 3]
    np.testing.assert_array_equal(np.asarray(out3[0]), np.asarray(ref[0]))
    # the compilation cache off: the plain jit, nothing written
    monkeypatch.setattr(_programs, "_folder", lambda: None)
    out4 = _programs.traced_once(static_argnames="n")(_traced_fn)(x, y, 3)
    np.testing.assert_array_equal(np.asarray(out4[0]), np.asarray(ref[0]))


def test_inertia_passes_share_rows_shapes_and_fold_fits_exactly():
    """The compliance refit's pass reuses the rows, Stribeck shapes and fold fits of the
    cutoffs the first pass holds (``memo``): the same candidates, bit for bit, as computed
    afresh."""
    from fricjax.identify import load_log
    from fricjax.identify.inertia import _fit_pass
    from fricjax.identify.synthetic import identification_experiment

    raw, _ = identification_experiment(speeds=np.geomspace(0.005, 0.4, 4), hold=0.8)
    log = load_log(raw)
    kw = dict(folds=5, max_attenuation=0.02, warn_rel=0.1, load=None, drift_tol=0.04,
              tie_rel=0.01)  # fmt: skip
    memo = {}
    _fit_pass(log, None, None, memo=memo, **kw)
    fits = sum(1 for k in memo if k[0] == "fit")
    shared = _fit_pass(log, None, 20.0, memo=memo, **kw)  # cutoffs 2 .. 20 Hz
    fresh = _fit_pass(log, None, 20.0, **kw)
    assert sum(1 for k in memo if k[0] == "fit") > fits  # new cutoffs were fitted
    assert ("rows", 2.0) in memo  # the lowest cutoff of both passes
    assert shared.candidates == fresh.candidates
    assert (shared.inertia, shared.bias, shared.fc, shared.fv) == (
        fresh.inertia, fresh.bias, fresh.fc, fresh.fv
    )  # fmt: skip
