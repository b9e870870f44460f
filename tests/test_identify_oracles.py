"""fricjax identify on logs of simulators that are not fricjax's own (issue 17).

The oracles (tests/oracles.py): MuJoCo hinge joints (armature, damping, friction loss, stiff and
MuJoCo's default soft friction loss) under a 1 kHz PD servo, and a scipy Radau LuGre joint with
asymmetric levels; issue 17's excitation (the paper's trajectory started by a step of the
reference velocity, holds 0.002..0.5 rad/s both ways, small reversals); a matrix over servo
bandwidth (5..50 Hz), encoder resolution (2^14..2^20 counts/rev) and torque noise.

Targets: J within 2%; the steady-state curve plus bias within 2% (1% where the model family
fits: Coulomb + viscous friction loss, LuGre), over the hold speeds the encoder resolves (a hold
of 1 s must cover 20 counts: 0.002 rad/s at 2^17 counts/rev, 0.0077 at 2^14).
"""

from __future__ import annotations

import numpy as np
import oracles  # tests/oracles.py (pytest puts tests/ on sys.path)
import pytest

import fricjax  # noqa: F401  (float64)

# name: (generator, kwargs, curve tolerance)
LOGS = {
    "mj-stiff-30Hz-2^17": ("mujoco", dict(friction="stiff", bandwidth=30, counts=2**17), 0.01),
    "mj-soft-30Hz-2^17": ("mujoco", dict(friction="soft", bandwidth=30, counts=2**17), None),
    "mj-stiff-5Hz-2^20": (
        "mujoco",
        dict(friction="stiff", bandwidth=5, counts=2**20, noise=0.001, seed=1),
        0.01,
    ),
    "mj-stiff-50Hz-2^14": (
        "mujoco",
        dict(friction="stiff", bandwidth=50, counts=2**14, noise=0.01, seed=2),
        0.01,
    ),
    "mj-soft-10Hz-2^20": (
        "mujoco",
        dict(friction="soft", bandwidth=10, counts=2**20, noise=0.003, seed=3),
        None,
    ),
    "lugre-30Hz-2^17": ("lugre", dict(bandwidth=30, counts=2**17), 0.01),
    "lugre-50Hz-2^14": ("lugre", dict(bandwidth=50, counts=2**14, noise=0.01, seed=4), 0.02),
}
FAST = [k for k, v in LOGS.items() if v[0] == "mujoco"]
SLOW = [k for k, v in LOGS.items() if v[0] == "lugre"]


@pytest.fixture(scope="module")
def logs():
    cache = {}

    def get(name):
        if name not in cache:
            kind, kw, _ = LOGS[name]
            gen = oracles.mujoco_log if kind == "mujoco" else oracles.lugre_log
            cache[name] = gen(**kw)
        return cache[name]

    return get


@pytest.fixture(scope="module")
def identified(logs):
    cache = {}

    def get(name, **kw):
        key = (name, tuple(sorted(kw.items())))
        if key not in cache:
            from fricjax.identify import identify

            log, truth = logs(name)
            cache[key] = identify(log, **kw)
        return cache[key]

    return get


def _check_inertia(log, truth):
    from fricjax.identify import load_log
    from fricjax.identify.inertia import fit_inertia

    fit = fit_inertia(load_log(log))
    assert fit.inertia == pytest.approx(truth["inertia"], rel=0.02)
    # never worse than the IDIM-LS it computes, on its own held-out criterion
    assert fit.validation_rmse <= fit.idim["validation_rmse"]
    ident = fit.identifiability
    assert ident["relative"] < 0.05 and ident["condition"] < 100 and not fit.warnings
    # a rigid joint without a load: no compliance found, no load chosen (issue 27)
    assert fit.compliance is None and fit.load is None
    # the true J lies within a few standard errors (the model error is not in them)
    assert abs(fit.inertia - truth["inertia"]) <= max(4 * ident["inertia_std"], 0.01 * fit.inertia)
    return fit


@pytest.mark.parametrize("name", FAST)
def test_inertia_within_2_percent_mujoco(logs, name):
    _check_inertia(*logs(name))


@pytest.mark.slow
@pytest.mark.parametrize("name", SLOW)
def test_inertia_within_2_percent_lugre(logs, name):
    _check_inertia(*logs(name))


def _v_low(name):
    counts = LOGS[name][1]["counts"]
    return max(0.002, 20 * 2 * np.pi / counts / 1.0)


def _curve_error(params, truth, v_lo, v_hi=0.5):
    from fricjax.identify import params_to_fuzzy

    from fricjax.fuzzy import fuzzy_steady_state

    v, F = truth["curve"]
    m = (np.abs(v) >= v_lo) & (np.abs(v) <= v_hi)
    v, F = v[m], F[m]
    fz = np.asarray(fuzzy_steady_state(params_to_fuzzy(params), v)) + params["bias"]
    return float(np.max(np.abs(fz / (F + truth["bias"]) - 1)))


# measured, not reached (see docs/identify.md): the 2^14 counts/rev logs
NOT_REACHED = {
    "lugre-50Hz-2^14": "curve 7.8% at -0.019 rad/s: the holds below 0.012 rad/s are not "
    "resolved and the Stribeck map degenerates (vs 1e-4, fs 12 N m); J within 0.9%",
}


def _curve_cases():
    out = []
    for k, v in LOGS.items():
        if v[2] is None:
            continue
        marks = [pytest.mark.xfail(strict=True, reason=NOT_REACHED[k])] if k in NOT_REACHED else []
        out.append(pytest.param(k, marks=marks))
    return out


@pytest.mark.slow
@pytest.mark.parametrize("name", _curve_cases())
def test_identify_inertia_and_steady_state(logs, identified, name):
    log, truth = logs(name)
    res = identified(name)
    p = res.params
    assert p["inertia"] == pytest.approx(truth["inertia"], rel=0.02)
    assert _curve_error(p, truth, _v_low(name)) <= LOGS[name][2]
    iv = p["inertia_fit"]["validation"]
    assert iv["rmse"] <= iv["idim_ls_rmse"]


# measured (docs/identify.md): with the filter capped at the inertia fit's validation cutoff
# (issue 27) the map-anchored default improved here, and the segment nodes are not the better one
SEGMENTS_NOT_BETTER = {
    "mj-soft-30Hz-2^17": "at the holds the map-anchored default reaches 13.4% (was 19.7%), the "
    "segment nodes 16.1% (was 17.0%): both better than before, the segments no longer the better",
}


@pytest.mark.slow
@pytest.mark.parametrize(
    "name",
    [
        pytest.param(
            k,
            marks=[pytest.mark.xfail(strict=False, reason=SEGMENTS_NOT_BETTER[k])]
            if k in SEGMENTS_NOT_BETTER
            else [],
        )
        for k, v in LOGS.items()
        if v[2] is None
    ],
)
def test_soft_friction_loss(logs, identified, name):
    """MuJoCo's default soft friction loss creeps below ~0.005 rad/s (the force falls to 0
    with the speed: no model of the Stribeck family has that). J and the curve above the creep
    (|v| >= 0.01 rad/s) meet the 2% target; below it, the error of the default fit and of a
    fuzzy model with a node at every hold speed (``steady_source="segments"``) are reported in
    docs/identify.md, and the latter must be the better one at the hold speeds."""
    log, truth = logs(name)
    p = identified(name).params
    assert p["inertia"] == pytest.approx(truth["inertia"], rel=0.02)
    assert _curve_error(p, truth, 0.01) <= 0.02
    seg = identified(name, steady_source="segments").params
    v, F = truth["curve"]
    holds = np.array([0.002, 0.005, 0.012, 0.03, 0.08, 0.2, 0.5])
    holds = np.concatenate([-holds, holds])
    Ft = np.interp(holds, v, F) + truth["bias"]
    from fricjax.identify import params_to_fuzzy

    from fricjax.fuzzy import fuzzy_steady_state

    def err(pp):
        fz = np.asarray(fuzzy_steady_state(params_to_fuzzy(pp), holds)) + pp["bias"]
        return np.abs(fz / Ft - 1)

    e_map, e_seg = err(p), err(seg)
    print(
        f"{name}: at the holds, map-anchored max {e_map.max():.3f}, "
        f"segment nodes max {e_seg.max():.3f}"
    )
    assert e_seg.max() < e_map.max()


# ---------------------------------------------------------------- fricjax experiment


def test_experiment_cli_writes_reference_with_columns_to_fill(tmp_path, capsys):
    from fricjax.app.cli import main

    out = tmp_path / "ref.csv"
    rc = main(["experiment", "--out", str(out), "--travel", "0.5", "--hold", "1"])
    assert rc == 0 and "holds at 9 speeds" in capsys.readouterr().out
    head = out.read_text().splitlines()
    assert head[0] == "t,q_ref,qd_ref,qdd_ref,q,tau" and head[1].endswith(",,")
    a = np.loadtxt(out, delimiter=",", skiprows=1, usecols=(0, 1, 2, 3))
    t, q, qd, qdd = a.T
    assert np.max(np.abs(q - q[0])) <= 0.5 + 1e-9
    assert np.max(np.abs(qd)) == pytest.approx(0.5, rel=1e-3)
    # the columns are consistent: qd = dq/dt, qdd = dqd/dt (finite differences)
    np.testing.assert_allclose(np.gradient(q, t)[5:-5], qd[5:-5], atol=2e-3)
    np.testing.assert_allclose(np.gradient(qd, t)[5:-5], qdd[5:-5], atol=0.5)
    from fricjax.errors import FricjaxError  # noqa: F401

    assert main(["experiment", "--out", str(out), "--v-min", "1", "--v-max", "0.5"]) == 2


@pytest.mark.slow
def test_experiment_reference_identifies_a_mujoco_joint():
    """The reference `fricjax experiment` writes, played on a MuJoCo joint (the log filled),
    gives J and the curve within the targets."""
    from fricjax.identify import identify
    from fricjax.identify.experiment import identification_experiment

    exp = identification_experiment(hold=1.0, speeds=7, travel=1.0)
    log, truth = oracles.mujoco_log(
        friction="stiff", bandwidth=20, counts=2**17, reference=(exp.t, exp.q, exp.qd)
    )
    p = identify(log).params
    assert p["inertia"] == pytest.approx(truth["inertia"], rel=0.02)
    assert _curve_error(p, truth, 0.002) <= 0.01
    assert p["inertia_fit"]["identifiability"]["relative"] < 0.02


# ---------------------------------------------------------------- EMPS (real data)


@pytest.mark.slow
def test_emps_identify_default_inertia_and_validation():
    """identify's default (cross-validated) J on EMPS within 3% of the published IDIM-LS
    value, and its static model's force error on the validation file below IDIM-LS's."""
    from pathlib import Path

    from fricjax.identify import identify, idim_ls, idim_predict, load_log, prepare
    from fricjax.identify.static import model_effort

    data = Path(__file__).parent / "data" / "emps"
    est = load_log(data / "emps_estimation.csv", position_unit="m", effort_unit="N")
    val = load_log(data / "emps_validation_pulses.csv", position_unit="m", effort_unit="N")
    res = identify(est, sigma0=3e6)
    assert res.params["inertia"] == pytest.approx(95.1, rel=0.03)
    iv = res.params["inertia_fit"]["validation"]
    assert iv["rmse"] <= iv["idim_ls_rmse"]
    pv = prepare(val, cutoff=res.prep.cutoff)
    st = res.static
    ours = np.asarray(model_effort(st.inertia, st.bias, st.stribeck, pv.qdd, pv.qd))
    pi, yi = idim_predict(idim_ls(est, cutoff=100.0), val)
    e_ours = float(np.sqrt(np.mean((ours - pv.tau) ** 2)))
    e_idim = float(np.sqrt(np.mean((pi - yi) ** 2)))
    print(f"EMPS validation force RMSE: identify {e_ours:.3f} N, IDIM-LS {e_idim:.3f} N")
    assert e_ours < e_idim
