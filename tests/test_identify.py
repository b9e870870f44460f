"""Tests of fricjax.identify: log loading and bad input, preparation, fits, gradients, CLI."""

from __future__ import annotations

import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from fricjax.identify import (
    Rows,
    auto_nodes,
    fit_fuzzy,
    fit_static,
    load_log,
    params_to_joint,
    prepare,
    simulate_fuzzy,
)

import fricjax  # noqa: F401  (float64)
from fricjax.errors import DataError
from fricjax.friction import StribeckParams, stribeck
from fricjax.fuzzy import FuzzyParams, Triangular, fuzzy_from_stribeck

DATA = Path(__file__).parent / "data" / "emps"


def _sine_log(n=2000, dt=1e-3, amp=0.5):
    t = dt * np.arange(n)
    q = amp * np.sin(2 * np.pi * 1.0 * t)
    tau = 0.01 * np.gradient(np.gradient(q, dt), dt) + 0.05 * np.sign(np.gradient(q, dt))
    return t, q, tau


def _write_csv(path, header, rows):
    with open(path, "w") as f:
        if header:
            f.write(header + "\n")
        for r in rows:
            f.write(",".join(str(x) for x in r) + "\n")
    return path


# ---------------------------------------------------------------- loading


def test_load_csv_npz_dataframe_agree(tmp_path):
    import pandas as pd

    t, q, tau = _sine_log()
    csv = _write_csv(tmp_path / "a.csv", "t,q,tau", zip(t, q, tau))
    np.savez(tmp_path / "a.npz", t=t, q=q, tau=tau)
    a = load_log(csv)
    b = load_log(tmp_path / "a.npz")
    c = load_log(pd.DataFrame({"t": t, "q": q, "tau": tau}))
    for x in (a, b, c):
        np.testing.assert_allclose(x.q, q, rtol=0, atol=1e-12)
        assert x.kind == "revolute" and x.dt == pytest.approx(1e-3)
        assert not x.info["resampled"]


def test_units_degrees_and_prismatic():
    t, q, tau = _sine_log()
    d = load_log({"t": t, "q": np.degrees(q), "tau": tau}, position_unit="deg")
    np.testing.assert_allclose(d.q, q, atol=1e-12)
    m = load_log({"t": t, "q": q, "tau": tau}, position_unit="m", effort_unit="N")
    assert m.kind == "prismatic" and m.units["tau"] == "N" and m.units["inertia"] == "kg"


def test_degrees_declared_as_radians_is_refused():
    t = 1e-3 * np.arange(5000)
    q_deg = 180.0 * np.sin(2 * np.pi * 0.5 * t) * 3  # +-540 deg
    with pytest.raises(DataError, match="looks like degrees"):
        load_log({"t": t, "q": q_deg, "tau": np.zeros_like(t)})
    load_log({"t": t, "q": q_deg, "tau": np.zeros_like(t)}, check_units=False)


def test_column_mapping():
    t, q, tau = _sine_log()
    lg = load_log({"time": t, "pos": q, "torque": tau}, columns="t=time,q=pos,tau=torque")
    np.testing.assert_allclose(lg.tau, tau)


def test_irregular_sampling_is_resampled_and_said():
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.5e-3, 1.5e-3, 3000))
    q = np.sin(t)
    lg = load_log({"t": t, "q": q, "tau": np.cos(t)})
    assert lg.info["resampled"] and "resampled" in lg.info["notes"][0]
    assert np.allclose(np.diff(lg.t), lg.dt)
    np.testing.assert_allclose(lg.q, np.sin(lg.t), atol=1e-6)


@pytest.mark.parametrize(
    "case, pattern",
    [
        ("missing", "missing column 'tau'"),
        ("nan", "row 11, column 'q'"),
        ("inf", "row 21, column 'tau'"),
        ("dup", "row 31, column 't'.*repeats"),
        ("back", "row 41, column 't'.*before"),
        ("short", "only 10 usable rows"),
        ("still", "no motion"),
        ("headerless", "row 1 is numbers, not a header"),
        ("empty", "empty"),
        ("text", "row 5, column 'q'.*not a number"),
    ],
)
def test_bad_input_messages(tmp_path, case, pattern):
    t, q, tau = _sine_log(200)
    rows = [list(r) for r in zip(t, q, tau)]
    header = "t,q,tau"
    if case == "missing":
        header, rows = "t,q,torque", rows
    elif case == "nan":
        rows[10][1] = "nan"
    elif case == "inf":
        rows[20][2] = "inf"
    elif case == "dup":
        rows[30][0] = rows[29][0]
    elif case == "back":
        rows[40][0] = rows[38][0]
    elif case == "short":
        rows = rows[:10]
    elif case == "still":
        rows = [[r[0], 0.1, r[2]] for r in rows]
    elif case == "headerless":
        header = None
    elif case == "text":
        rows[4][1] = "abc"
    path = tmp_path / "log.csv"
    if case == "empty":
        path.write_text("")
    else:
        _write_csv(path, header, rows)
    with pytest.raises(DataError, match=pattern) as e:
        load_log(path)
    assert "\n" not in str(e.value)


def test_drop_bad_rows_reports_count(tmp_path):
    t, q, tau = _sine_log(300)
    rows = [list(r) for r in zip(t, q, tau)]
    rows[10][1] = "nan"
    rows[20][2] = "inf"
    rows[31][0] = rows[30][0]
    path = _write_csv(tmp_path / "x.csv", "t,q,tau", rows)
    # the dropped rows leave time gaps, which are never filled with invented samples
    with pytest.raises(DataError, match=r"jumps by 0.002 s .* from row 10 to row 12 \(3 such gaps"):
        load_log(path, drop_bad_rows=True)
    lg = load_log(path, drop_bad_rows=True, gaps="longest")
    assert lg.info["dropped_rows"] == 3
    assert lg.info["dropped"] == {"non_finite": 2, "duplicate_time": 1, "backwards_time": 0}
    assert lg.info["rows_used"] == 297
    # the longest gap-free part: data rows 33..300 (1-based), real rows only, nothing resampled
    assert [s["samples"] for s in lg.info["segments"]] == [10, 9, 10, 268]
    assert lg.info["samples"] == len(lg.t) == 268 and not lg.info["resampled"]
    np.testing.assert_array_equal(lg.t, t[32:])


# ---------------------------------------------------------------- preparation


def test_prepare_zero_phase_derivatives():
    dt = 1e-3
    t = dt * np.arange(4000)
    q = 0.3 * np.sin(2 * np.pi * 0.7 * t)
    lg = load_log({"t": t, "q": q, "tau": np.zeros_like(t)})
    p = prepare(lg, cutoff=20.0)
    w = 2 * np.pi * 0.7
    inner = slice(500, -500)
    np.testing.assert_allclose(p.qd[inner], 0.3 * w * np.cos(w * t[inner]), atol=1e-4)
    np.testing.assert_allclose(p.qdd[inner], -0.3 * w * w * np.sin(w * t[inner]), atol=1e-3)


def test_constant_velocity_segments_found():
    from fricjax.identify import find_constant_velocity, find_reversals

    from fricjax.reference import constant_velocity

    ref = constant_velocity([0.01, -0.01, 0.1, -0.1], hold=1.0, ramp=0.3)
    res = 2 * np.pi / 2**20
    q = np.round(ref.q / res) * res
    lg = load_log({"t": ref.t, "q": q, "tau": np.zeros_like(q)})
    p = prepare(lg)
    segs = find_constant_velocity(p)
    vel = sorted(round(s.velocity, 4) for s in segs)
    assert vel == [-0.1, -0.01, 0.01, 0.1]
    assert len(find_reversals(p)) == 3


# ---------------------------------------------------------------- fits


def test_static_fit_recovers_exact_parameters():
    rng = np.random.default_rng(1)
    true = StribeckParams(0.04, 0.04, 0.065, 0.06, 0.015, 1.5, 0.02)
    v = np.concatenate([np.geomspace(1e-3, 0.5, 150), -np.geomspace(1e-3, 0.5, 150)])
    qdd = rng.normal(size=v.size)
    tau = 0.012 * qdd + np.asarray(stribeck(true, v)) + 0.003
    fit = fit_static(Rows(qdd, v, tau, np.ones_like(v)))
    assert fit.inertia == pytest.approx(0.012, rel=1e-5)
    assert fit.bias == pytest.approx(0.003, rel=1e-4)
    for k in ("fc_pos", "fs_pos", "fs_neg", "vs", "delta", "fv"):
        assert getattr(fit.stribeck, k) == pytest.approx(getattr(true, k), rel=1e-3), k


def test_static_fit_known_bias_gives_asymmetric_coulomb():
    v = np.concatenate([np.geomspace(1e-3, 0.5, 100), -np.geomspace(1e-3, 0.5, 100)])
    true = StribeckParams(0.05, 0.03, 0.05, 0.03, 0.01, 2.0, 0.01)
    tau = np.asarray(stribeck(true, v))
    fit = fit_static(Rows(np.zeros_like(v), v, tau, np.ones_like(v)), bias=0.0)
    assert fit.stribeck.fc_pos == pytest.approx(0.05, rel=1e-3)
    assert fit.stribeck.fc_neg == pytest.approx(0.03, rel=1e-3)


def _fuzzy_truth():
    st = StribeckParams.symmetric(0.04, 0.065, 0.02, 2.0, 0.02)
    nodes = auto_nodes(0.002, 0.5, 3)
    return st, fuzzy_from_stribeck(st, nodes, 2e3)


def test_scan_matches_steady_state_and_reference_loop():
    st, p = _fuzzy_truth()
    v = jnp.full(3000, 0.03)
    from fricjax.fuzzy import fuzzy_steady_state

    f = simulate_fuzzy(p, v, 1e-3)
    assert float(f[-1]) == pytest.approx(float(fuzzy_steady_state(p, 0.03)), rel=1e-9)
    # against a plain Python loop of the exact exponential
    vv = 0.05 * np.sin(np.linspace(0, 6, 400))
    z, out = 0.0, [0.0]
    from fricjax.fuzzy import fuzzy_alpha

    for k in range(399):
        vm = 0.5 * (vv[k] + vv[k + 1])
        a = -float(fuzzy_alpha(p, vm))
        h = 1e-3
        z = z * np.exp(-a * h) + (vm * h if a == 0 else vm * (1 - np.exp(-a * h)) / a)
        out.append(z)
    ref = p.sigma0 * np.asarray(out) + p.d0 * vv
    np.testing.assert_allclose(np.asarray(simulate_fuzzy(p, vv, 1e-3)), ref, atol=1e-12)


def test_scan_gradient_matches_finite_differences_through_zero_velocity():
    _, p = _fuzzy_truth()
    v = jnp.asarray(0.02 * np.sin(np.linspace(0, 12, 1500)))  # crosses v = 0 several times
    v = v.at[200:260].set(0.0)  # and rests exactly at 0

    def loss(alpha, d0):
        q = p._replace(alpha=alpha, d0=d0)
        return jnp.sum(simulate_fuzzy(q, v, 1e-3) ** 2)

    g_a, g_d = jax.grad(loss, argnums=(0, 1))(p.alpha, p.d0)
    assert np.all(np.isfinite(g_a)) and np.isfinite(g_d)
    for i in (1, len(p.alpha) // 2 - 1, len(p.alpha) // 2 + 1):
        e = np.zeros(len(p.alpha))
        h = 1e-6 * abs(float(p.alpha[i]))
        e[i] = h
        fd = (loss(p.alpha + e, p.d0) - loss(p.alpha - e, p.d0)) / (2 * h)
        assert float(g_a[i]) == pytest.approx(float(fd), rel=1e-5, abs=1e-12)
    fd = (loss(p.alpha, p.d0 + 1e-7) - loss(p.alpha, p.d0 - 1e-7)) / 2e-7
    assert float(g_d) == pytest.approx(float(fd), rel=1e-6)


@pytest.mark.parametrize("method", ["lm", "lbfgs"])
def test_fuzzy_fit_recovers_levels_from_its_own_data(method):
    st, p = _fuzzy_truth()
    t = 1e-3 * np.arange(6000)
    v = 0.3 * np.sin(2 * np.pi * 0.25 * t) * np.exp(-0.3 * t) + 0.002 * np.sign(np.sin(t))
    target = np.asarray(simulate_fuzzy(p, v, 1e-3))
    from fricjax.friction import stribeck_level

    true_lev = np.asarray(stribeck_level(st, p.nodes))
    start = true_lev * (1 + 0.1 * np.cos(np.arange(len(true_lev))))
    fit = fit_fuzzy(p.nodes, start, 0.03, p.sigma0, v, 1e-3, target, method=method, maxiter=60)
    assert fit.loss < 1e-4 * fit.loss_start
    assert float(fit.fuzzy.d0) == pytest.approx(0.02, rel=1e-3)
    nz = np.abs(np.asarray(p.nodes)) > 0
    used = nz & (np.abs(np.asarray(p.nodes)) <= np.max(np.abs(v)))
    np.testing.assert_allclose(fit.levels[used], true_lev[used], rtol=2e-3)


# ---------------------------------------------------------------- EMPS (real data)


@pytest.fixture(scope="module")
def emps():
    est = load_log(DATA / "emps_estimation.csv", position_unit="m", effort_unit="N")
    val = load_log(DATA / "emps_validation_pulses.csv", position_unit="m", effort_unit="N")
    return est, val


PUBLISHED = {"M": 95.1, "Fv": 203.5, "Fc": 20.4, "offset": -3.16}


def test_emps_idim_ls_baseline_matches_published(emps):
    from fricjax.identify import idim_ls

    r = idim_ls(emps[0], cutoff=100.0)
    got = {"M": r.inertia, "Fv": r.fv, "Fc": r.fc, "offset": r.offset}
    # measured: M +0.01%, Fv +0.37%, Fc -0.38%, offset +0.21% (the published figures are rounded)
    for k, v in PUBLISHED.items():
        assert got[k] == pytest.approx(v, rel=0.005), k


@pytest.mark.slow
def test_emps_fricjax_fit_and_validation(emps):
    from fricjax.identify import (
        find_constant_velocity,
        find_reversals,
        idim_ls,
        idim_predict,
    )
    from fricjax.identify.pipeline import _rows
    from fricjax.identify.prepare import _velocity_noise
    from fricjax.identify.static import model_effort

    est, val = emps
    p = prepare(est)
    rows = _rows(p, find_constant_velocity(p), find_reversals(p), 10 * _velocity_noise(p))
    cv = fit_static(rows, with_stribeck=False)  # the IDIM model class, fricjax's optimizer
    got = {"M": cv.inertia, "Fv": cv.stribeck.fv, "Fc": cv.stribeck.fc_pos, "offset": cv.bias}
    # measured: M +0.25%, Fv -2.0%, Fc +2.1%, offset +2.6% (its own segment rows, not IDIM's)
    for k, v in PUBLISHED.items():
        assert got[k] == pytest.approx(v, rel=0.03), k
    full = fit_static(rows)  # with the Stribeck term
    pv = prepare(val, cutoff=p.cutoff)
    ours = np.asarray(model_effort(full.inertia, full.bias, full.stribeck, pv.qdd, pv.qd))
    idim = idim_ls(est, cutoff=100.0)
    pi, yi = idim_predict(idim, val)
    e_ours = np.sqrt(np.mean((ours - pv.tau) ** 2))
    e_idim = np.sqrt(np.mean((pi - yi) ** 2))
    assert e_ours <= e_idim


# ---------------------------------------------------------------- params and CLI


def test_cli_bad_input_exit_2_no_output(tmp_path, capsys):
    from fricjax.app.cli import main

    t, q, tau = _sine_log(200)
    rows = [list(r) for r in zip(t, q, tau)]
    rows[10][1] = "nan"
    log = _write_csv(tmp_path / "bad.csv", "t,q,tau", rows)
    out = tmp_path / "p.json"
    rc = main(["identify", str(log), "--out", str(out), "--no-progress"])
    assert rc == 2
    err = capsys.readouterr().err.strip()
    assert "row 11" in err and "Traceback" not in err and len(err.splitlines()) == 1
    assert not out.exists() and not list(tmp_path.glob(".p.json*"))


def test_params_roundtrip_to_joint(tmp_path):
    from fricjax.identify import load_params

    from fricjax.io import write_json_atomic

    st, p = _fuzzy_truth()
    d = {
        "format": "fricjax.params/1",
        "inertia": 0.01,
        "bias": 0.001,
        "stribeck": st._asdict(),
        "sigma0": 2e3,
        "fuzzy": {
            "nodes": np.asarray(p.nodes).tolist(),
            "alpha": np.asarray(p.alpha).tolist(),
            "sigma0": 2e3,
            "d0": 0.02,
            "membership": "triangular",
        },
    }
    write_json_atomic(tmp_path / "p.json", d)
    back = load_params(tmp_path / "p.json")
    j = params_to_joint(back)
    assert j.inertia == 0.01 and j.friction.sigma0 == 2e3
    assert j.load is None  # a file written before the "load" block: no load
    d["load"] = {"model": "gravity", "order": 1, "sin": [1.2], "cos": [-0.5]}
    write_json_atomic(tmp_path / "g.json", d)
    jg = params_to_joint(load_params(tmp_path / "g.json"))
    assert jg.load.sin == (1.2,) and jg.load.cos == (-0.5,)
    d["load"] = {"order": 1, "sin": "x", "cos": []}
    write_json_atomic(tmp_path / "h.json", d)
    with pytest.raises(DataError, match="load.sin"):
        load_params(tmp_path / "h.json")
    fz = params_to_joint(back, model="fuzzy").friction
    assert isinstance(fz, FuzzyParams) and isinstance(fz.membership, Triangular)
    (tmp_path / "q.json").write_text(json.dumps({"format": "other"}))
    with pytest.raises(DataError, match="format"):
        load_params(tmp_path / "q.json")


def test_effective_samples_of_ar1_matches_its_autocorrelation_time():
    from fricjax.identify.dynamic import effective_samples

    rho, n = 0.9, 40000
    rng = np.random.default_rng(3)
    e = rng.standard_normal(n)
    x = np.zeros(n)
    for k in range(1, n):
        x[k] = rho * x[k - 1] + e[k]
    tau = (1 + rho) / (1 - rho)  # integrated autocorrelation time of an AR(1)
    assert effective_samples(x) == pytest.approx(n / tau, rel=0.2)
    assert effective_samples(e) == pytest.approx(n, rel=0.1)


def test_uncertainty_box_covers_the_truth_of_a_synthetic_fuzzy_joint():
    """Friction of eq. 9 with known sigma0, d0 plus coloured noise: the box's sigma0 interval
    and d0 half-width contain the truth, and are narrow (bounded well inside the estimate)."""
    from fricjax.identify import uncertainty_box
    from fricjax.identify.dynamic import effective_samples, fit_sigma0
    from scipy import signal

    nodes = np.array([-0.5, -0.05, -0.005, 0, 0.005, 0.05, 0.5])
    lev = np.array([0.05, 0.045, 0.065, 1, 0.065, 0.045, 0.05])
    s0, d0, dt = 300.0, 0.02, 1e-3
    alpha = np.where(nodes != 0, -s0 * np.abs(nodes) / lev, 0)
    p = FuzzyParams(jnp.asarray(nodes), jnp.asarray(alpha), s0, d0)
    t = np.arange(0, 6, dt)
    v = 0.5 * np.sin(2 * np.pi * t)
    b, a = signal.butter(2, 0.05)
    noise = signal.lfilter(b, a, np.random.default_rng(1).standard_normal(len(t)))
    y = np.asarray(simulate_fuzzy(p, v, dt)) + 0.002 * noise / noise.std()
    rev = np.flatnonzero(np.diff(np.sign(v)) != 0)
    wins = [(max(0, i - 150), min(len(t), i + 150)) for i in rev]
    s_hat, _, curve, res = fit_sigma0(nodes, lev, d0, v, dt, y, wins, return_residual=True)
    fit = fit_fuzzy(nodes, lev, 0.03, s_hat, v, dt, y)
    box = uncertainty_box(
        s_hat, curve, effective_samples(res), float(fit.fuzzy.d0), fit.d0_halfwidth
    )
    lo, hi = box["sigma0_interval"]
    assert box["sigma0_identifiable"] and lo <= s0 <= hi
    assert abs(s_hat - s0) <= box["dsigma0"] < 0.2 * s_hat
    assert abs(float(fit.fuzzy.d0) - d0) <= box["dd0"] < 0.5 * float(fit.fuzzy.d0)
    # a flat error curve (not identifiable): the box is the bound, sigma0 itself
    flat = [(float(s), 1.0) for s in np.geomspace(10, 1e6, 20)]
    box = uncertainty_box(1e3, flat, 100.0, 0.02, float("inf"))
    assert not box["sigma0_identifiable"] and box["dsigma0"] == 1e3 and box["dd0"] == 0.02
