"""Issue 27: what real joints add, on MuJoCo logs of our own making (tests/oracles.py).

* a gravity-loaded link (m g l = 2.0 N m, J 0.08 kg m^2, encoder zero 0.4 rad off the
  horizontal, Coulomb 0.3, viscous 0.15; 25 Hz PD, 2^16 counts/rev): J within 3%, m g l
  within 3%, Coulomb within 5%;
* a two-mass compliant joint (motor 0.006 + link 0.012 kg m^2, first resonance 35 Hz,
  damping ratio 0.02, Coulomb 0.3, viscous 0.1 on the motor; 30 Hz PD on the motor encoder,
  2^17 counts/rev), no flags: J within 5% of the total inertia, Coulomb and viscous within 5%;
* a rigid joint with a sharp Coulomb level (MuJoCo stiff friction loss 0.35, viscous 0.12):
  the static level at least the Coulomb level, or Coulomb + viscous chosen;
* an all-zero (or constant) effort column: exit 2, naming the column.

All logged under a 1 kHz PD with encoder quantization and amplifier torque noise into the
plant; no raw numpy warning may reach the user (RuntimeWarnings are errors here).
"""

from __future__ import annotations

import warnings

import numpy as np
import oracles  # tests/oracles.py
import pytest

import fricjax  # noqa: F401  (float64)

COMPLIANT = dict(motor_inertia=0.006, link_inertia=0.012, zeta=0.02, bandwidth=30.0, counts=2**17)


@pytest.fixture(scope="module")
def gravity():
    return oracles.gravity_log()


@pytest.fixture(scope="module")
def compliant():
    return oracles.compliant_log(**COMPLIANT)


@pytest.fixture(scope="module")
def sharp():
    return oracles.mujoco_log(fc=0.35, fv=0.12, bias=0.0)


def _no_warnings(fn, *a, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        return fn(*a, **kw)


def _fit_inertia(log, **kw):
    from fricjax.identify import load_log
    from fricjax.identify.inertia import fit_inertia

    return _no_warnings(fit_inertia, load_log(log), **kw)


def _write_npz(path, log):
    np.savez(path, **log)
    return str(path)


# ---------------------------------------------------------------- the plant's load term


def test_plant_load_is_a_pendulum_like_scipys():
    """The plant's position-dependent load: a frictionless link falling from 0.5 rad under
    ``m g l sin(q + q0)`` follows scipy's Radau solution of ``J qdd = -m g l sin(q + q0)``."""
    import jax
    from scipy.integrate import solve_ivp

    from fricjax.friction import StribeckParams
    from fricjax.plant import Joint, PlantState, PositionLoad, load_torque, plant_substep

    mgl, q0, J, dt = 2.0, 0.4, 0.08, 1e-4
    load = PositionLoad((mgl * np.cos(q0),), (mgl * np.sin(q0),))
    np.testing.assert_allclose(load_torque(load, 0.3), mgl * np.sin(0.3 + q0), rtol=1e-12)
    j = Joint(J, StribeckParams.symmetric(0.0, 0.0, 0.01, 2.0, 0.0), load=load)

    def step(s, _):
        s, _ = plant_substep(j, s, 0.0, dt)
        return s, s.q

    _, q = jax.lax.scan(step, PlantState(0.5, 0.0, 0.0, 0.5, 0.0), None, length=10000)
    sol = solve_ivp(
        lambda t, x: [x[1], -mgl * np.sin(x[0] + q0) / J],
        (0, 1.0),
        [0.5, 0.0],
        t_eval=dt * np.arange(1, 10001),
        method="Radau",
        rtol=1e-10,
        atol=1e-12,
    )
    assert np.max(np.abs(np.asarray(q) - sol.y[0])) < 1e-5  # swings over +-0.9 rad


# ---------------------------------------------------------------- no silent nonsense


@pytest.mark.parametrize("value", [0.0, 0.5])
def test_zero_or_constant_effort_is_refused_exit_2(tmp_path, capsys, value):
    from fricjax.app.cli import main

    t = 1e-3 * np.arange(3000)
    q = 0.5 * np.sin(2 * np.pi * t)
    log = _write_npz(tmp_path / "z.npz", {"t": t, "q": q, "tau": value + 0 * t})
    out = tmp_path / "p.json"
    assert main(["identify", log, "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert "effort column 'tau'" in err and len(err.splitlines()) == 1
    assert ("all zero" in err) == (value == 0.0) and not out.exists()


def test_load_option_is_checked(tmp_path, capsys):
    from fricjax.identify.inertia import parse_load

    from fricjax.app.cli import main

    assert [parse_load(x) for x in ("auto", "none", "gravity", "fourier:4")] == [None, 0, 1, 4]
    t = 1e-3 * np.arange(3000)
    log = _write_npz(tmp_path / "a.npz", {"t": t, "q": np.sin(t), "tau": np.cos(t)})
    assert main(["identify", log, "--load", "fourier:x", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "--load" in err and "fourier:N" in err


def test_stribeck_exponent_at_its_bound_evaluates_without_overflow():
    from fricjax.identify.pipeline import stribeck_decay

    v = np.array([0.0, 1e-3, 0.0099, 0.0101, 0.5, -2.0])
    e = _no_warnings(stribeck_decay, v, 0.01, 2821.0)
    np.testing.assert_allclose(e, [1.0, 1.0, 1.0, 0.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(stribeck_decay(v, 0.01, 2.0), np.exp(-((np.abs(v) / 0.01) ** 2)))


# ---------------------------------------------------------------- the inertia fit


def test_gravity_link_load_and_inertia(gravity):
    log, tr = gravity
    fit = _fit_inertia(log)
    assert fit.load["model"] == "gravity"
    assert fit.inertia == pytest.approx(tr["inertia"], rel=0.03)
    assert fit.load["mgl"] == pytest.approx(tr["mgl"], rel=0.03)
    assert fit.fc == pytest.approx(tr["fc"], rel=0.05)
    # the identified load against MuJoCo's own gravity torque over the logged positions
    from fricjax.identify.inertia import load_torque

    qs = np.linspace(np.min(log["q"]), np.max(log["q"]), 50)
    g_true = np.interp(qs, tr["load_q"], tr["load_tau"])
    assert np.max(np.abs(load_torque(fit.load, qs) - g_true)) < 0.03 * tr["mgl"]
    none = _fit_inertia(log, load="none")  # what identify did before: J far off
    print(
        f"gravity: J {fit.inertia:.5g} (without the load {none.inertia:.4g}), "
        f"m g l {fit.load['mgl']:.5g}, fc {fit.fc:.4g}, fv {fit.fv:.4g}"
    )
    assert abs(none.inertia / tr["inertia"] - 1) > 0.1


def test_compliant_joint_found_and_capped(compliant):
    log, tr = compliant
    fit = _fit_inertia(log)
    comp = fit.compliance
    assert comp is not None and comp["cap_hz"] < tr["antiresonance"]
    assert fit.cutoff <= comp["cap_hz"] and fit.load is None
    assert fit.inertia == pytest.approx(tr["inertia"], rel=0.05)
    assert fit.fc == pytest.approx(tr["fc"], rel=0.05)
    assert fit.fv == pytest.approx(tr["fv"], rel=0.05)
    print(f"compliant: J {fit.inertia:.5g} (total {tr['inertia']}), cap {comp['cap_hz']:.3g} Hz")


# ---------------------------------------------------------------- the whole identification


@pytest.mark.slow
def test_identify_gravity_link_cli(gravity, tmp_path, capsys):
    from fricjax.identify import load_params, params_to_joint

    from fricjax.app.cli import main

    log, tr = gravity
    out = tmp_path / "p.json"
    rc = _no_warnings(main, ["identify", _write_npz(tmp_path / "g.npz", log), "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 0 and "RuntimeWarning" not in err and "load: gravity" in err
    p = load_params(out)
    s = p["stribeck"]
    print(
        f"gravity identify: J {p['inertia']:.5g}, m g l {p['load']['mgl']:.5g}, "
        f"fc {s['fc_pos']:.4g}/{s['fc_neg']:.4g}, fv {s['fv']:.4g}"
    )
    assert p["inertia"] == pytest.approx(tr["inertia"], rel=0.03)
    assert p["load"]["mgl"] == pytest.approx(tr["mgl"], rel=0.03)
    assert min(s["fc_pos"], s["fc_neg"]) == pytest.approx(tr["fc"], rel=0.05)
    assert max(s["fc_pos"], s["fc_neg"]) == pytest.approx(tr["fc"], rel=0.05)
    j = params_to_joint(p)
    assert j.load is not None and len(j.load.sin) == p["load"]["order"]


@pytest.mark.slow
def test_identify_compliant_joint_no_flags(compliant, tmp_path, capsys):
    from fricjax.identify import load_params

    from fricjax.app.cli import main

    log, tr = compliant
    path = _write_npz(tmp_path / "c.npz", log)
    out = tmp_path / "p.json"
    assert _no_warnings(main, ["identify", path, "--out", str(out), "--no-progress"]) == 0
    err = capsys.readouterr().err
    assert "compliance found from the log" in err and "--resonance" not in err
    p = load_params(out)
    s = p["stribeck"]
    print(f"compliant identify: J {p['inertia']:.5g}, fc {s['fc_pos']:.4g}, fv {s['fv']:.4g}")
    assert p["inertia"] == pytest.approx(tr["inertia"], rel=0.05)
    assert s["fc_pos"] == pytest.approx(tr["fc"], rel=0.05)
    assert s["fv"] == pytest.approx(tr["fv"], rel=0.05)
    assert "implausible" not in err  # fs < fc at noise level: Coulomb + viscous instead
    # --resonance given: no warning asks for it
    args = ["identify", path, "--out", str(out), "--no-progress", "--resonance", "35"]
    assert _no_warnings(main, args) == 0
    assert "--resonance" not in capsys.readouterr().err


@pytest.mark.slow
def test_identify_sharp_coulomb_simplest_model(sharp):
    from fricjax.identify import identify

    log, tr = sharp
    p = _no_warnings(identify, log).params
    s = p["stribeck"]
    print(
        f"sharp: model {p['fit']['static_model']['model']}, fc {s['fc_pos']:.4g}, "
        f"fs {s['fs_pos']:.4g}, fv {s['fv']:.4g}"
    )
    cv = p["fit"]["static_model"]["model"] == "coulomb-viscous"
    assert cv or min(s["fs_pos"], s["fs_neg"]) >= max(s["fc_pos"], s["fc_neg"])
    assert s["fc_pos"] == pytest.approx(tr["fc"], rel=0.05)
    assert s["fv"] == pytest.approx(tr["fv"], rel=0.05)
    # the fuzzy model over the logged motion is compared with the holds: off by > 10% is said
    off = [
        g
        for g in p["quality"]["segments"]
        if abs(g["fuzzy_model"] - g["friction"]) > 0.1 * abs(g["friction"])
    ]
    assert bool(off) == any("off the holds" in w for w in p["warnings"])
