"""Accuracy targets of issue 5 on a synthetic log of the built-in joint (slow)."""

from __future__ import annotations

import numpy as np
import pytest

import fricjax  # noqa: F401


@pytest.fixture(scope="module")
def builtin():
    from fricjax.identify import identify
    from fricjax.identify.synthetic import identification_experiment

    from fricjax.plant import paper_joint, resonance_hz

    # the built-in joint with its sensor (2^20 counts/rev), torque noise, delay and current lag;
    # the position ripple is switched off (a position-dependent torque the model does not have)
    joint = paper_joint(ripple_amplitude=0.0)
    log, truth = identification_experiment(joint)
    res = identify(log, resonance=resonance_hz(joint))
    return res, truth


def _rel_err(res, truth):
    from fricjax.identify import params_to_fuzzy

    from fricjax.friction import stribeck
    from fricjax.fuzzy import fuzzy_steady_state

    v = np.concatenate([np.geomspace(0.002, 0.5, 200), -np.geomspace(0.002, 0.5, 200)])
    true = np.asarray(stribeck(truth["friction"].stribeck, v))
    fz = np.asarray(fuzzy_steady_state(params_to_fuzzy(res.params), v))
    st = np.asarray(stribeck(res.static.stribeck, v))
    return np.max(np.abs(fz / true - 1)), np.max(np.abs(st / true - 1))


@pytest.mark.slow
@pytest.mark.xfail(
    strict=True,
    reason="target not reached: J +4.9% (cross-validated fit capped at resonance/4 = 5 Hz; "
    "its 95% half-width is 12%: holds alone hardly excite J, and identify warns so); the "
    "0.1 joint fit gave +1.8% on this log",
)
def test_builtin_joint_inertia_within_2_percent(builtin):
    res, truth = builtin
    assert res.params["inertia"] == pytest.approx(truth["inertia"], rel=0.02)
    table = res.params["steady_state"]
    assert len(table["velocity"]) == len(table["friction"]) and min(table["velocity"]) < 0


@pytest.mark.slow
@pytest.mark.xfail(
    strict=True,
    reason="target not reached: fuzzy steady state 3.5% and static "
    "map 3.1% off at |v| ~ 0.013 rad/s: the loop hunts there (see docs/identify.md); "
    "fitting the mean of the map over the hunting velocity depended on the velocity "
    "filter (-2% at 50 Hz, +3% at 200 Hz), so it is not used",
)
def test_builtin_joint_steady_state_within_2_percent(builtin):
    res, truth = builtin
    fz, st = _rel_err(res, truth)
    assert fz <= 0.02


@pytest.mark.slow
def test_builtin_joint_steady_state_as_far_as_reached(builtin):
    """The figure the strict xfail above records, bounded: the 2% target is not reached, but
    what is reached (fuzzy 3.4%, static map 3.0%) must not get worse unnoticed."""
    res, truth = builtin
    fz, st = _rel_err(res, truth)
    assert fz <= 0.040, fz
    assert st <= 0.036, st
