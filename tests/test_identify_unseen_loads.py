"""Issue 27 item 5: compliant and gravity joints of our own making, other masses, lengths,
resonances, encoders and servos than tests/test_identify_load.py's (MuJoCo, tests/oracles.py):

* two-mass A: motor 0.003 + link 0.009 kg m^2, first resonance 25 Hz (antiresonance 12.5 Hz),
  Coulomb 0.25, viscous 0.08; 25 Hz PD, 2^16 counts/rev (the log on which identify returned
  J +20% at the 2 Hz candidate, 95% half-width 66%, although it had found the compliance);
* two-mass B: motor 0.005 + link 0.010, resonance 18 Hz (antiresonance 10.4 Hz), damping ratio
  0.03, Coulomb 0.4, viscous 0.05; 12 Hz PD, 2^14 counts/rev, torque noise 0.005 N m;
* gravity link: m g l 0.6 N m, J 0.025 kg m^2, encoder zero -0.3 rad off the horizontal,
  Coulomb 0.2, viscous 0.05; 15 Hz PD, 2^15 counts/rev.

Targets (issue 27), no flags: compliant J within 5% of the total inertia, Coulomb and viscous
within 5%; gravity J 3%, m g l 3%, Coulomb 5%. B and the gravity link use a shorter excitation
(holds at 0.01, 0.1, 0.5 rad/s of 0.8 s: 19.75 s). The candidates' tie rule is checked on stubs.
"""

from __future__ import annotations

import warnings

import numpy as np
import oracles  # tests/oracles.py
import pytest

import fricjax  # noqa: F401  (float64)

SHORT = dict(speeds=(0.01, 0.1, 0.5), hold=0.8)
COMP_A = dict(
    motor_inertia=0.003, link_inertia=0.009, resonance=25.0, fc=0.25, fv=0.08, counts=2**16,
    seed=11,
)  # fmt: skip
COMP_B = dict(
    motor_inertia=0.005, link_inertia=0.010, resonance=18.0, zeta=0.03, fc=0.4, fv=0.05,
    bandwidth=12.0, counts=2**14, noise=0.005, seed=12, **SHORT,
)  # fmt: skip
GRAV = dict(
    mgl=0.6, inertia=0.025, q0=-0.3, fc=0.2, fv=0.05, bandwidth=15.0, counts=2**15,
    noise=0.003, seed=13, **SHORT,
)  # fmt: skip


@pytest.fixture(scope="module")
def comp_a():
    return oracles.compliant_log(**COMP_A)


def _fit_inertia(log):
    from fricjax.identify import load_log
    from fricjax.identify.inertia import fit_inertia

    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        return fit_inertia(load_log(log))


def _check_compliant(log, tr):
    fit = _fit_inertia(log)
    comp = fit.compliance
    print(
        f"J {fit.inertia:.5g} ({fit.inertia / tr['inertia'] - 1:+.2%}) at {fit.cutoff:.3g} Hz "
        f"{fit.model}, fc {fit.fc:.4g}, fv {fit.fv:.4g}, cap {comp and comp['cap_hz']:.3g} Hz"
    )
    assert comp is not None and comp["resonance_above_hz"] < tr["resonance"]
    assert fit.cutoff <= comp["cap_hz"] * (1 + 1e-9) and fit.load is None
    assert fit.inertia == pytest.approx(tr["inertia"], rel=0.05)
    assert fit.fc == pytest.approx(tr["fc"], rel=0.05)
    assert fit.fv == pytest.approx(tr["fv"], rel=0.05)
    # the chosen J is determined by its rows (the 2 Hz candidate's was not: 66%)
    assert fit.identifiability["relative"] < 0.1 and not fit.warnings


def test_compliant_a_found_and_j_within_5_percent(comp_a):
    _check_compliant(*comp_a)


def test_compliant_b_lower_resonance_coarse_encoder():
    _check_compliant(*oracles.compliant_log(**COMP_B))


def test_gravity_link_other_mass_and_length():
    log, tr = oracles.gravity_log(**GRAV)
    fit = _fit_inertia(log)
    print(f"gravity: J {fit.inertia:.5g}, m g l {fit.load['mgl']:.5g}, fc {fit.fc:.4g}")
    assert fit.load["model"] == "gravity" and fit.compliance is None
    assert fit.inertia == pytest.approx(tr["inertia"], rel=0.03)
    assert fit.load["mgl"] == pytest.approx(tr["mgl"], rel=0.03)
    assert fit.fc == pytest.approx(tr["fc"], rel=0.05)


@pytest.mark.slow
def test_identify_compliant_a_cli_says_what_it_found(comp_a, tmp_path, capsys):
    """No flags: the targets on params, and the drive's assumption agrees with the compliance
    printed (it said "a rigid joint (none is visible in a log)" right after finding one)."""
    from fricjax.identify import load_params

    from fricjax.app.cli import main

    log, tr = comp_a
    path = tmp_path / "a.npz"
    np.savez(path, **log)
    out = tmp_path / "p.json"
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        assert main(["identify", str(path), "--out", str(out), "--no-progress"]) == 0
    err = capsys.readouterr().err
    p = load_params(out)
    s = p["stribeck"]
    print(f"compliant A identify: J {p['inertia']:.5g}, fc {s['fc_pos']:.4g}, fv {s['fv']:.4g}")
    assert p["inertia"] == pytest.approx(tr["inertia"], rel=0.05)
    for k in ("fc_pos", "fc_neg"):
        assert s[k] == pytest.approx(tr["fc"], rel=0.05)
    assert s["fv"] == pytest.approx(tr["fv"], rel=0.05)
    comp = p["inertia_fit"]["compliance"]
    assert comp["resonance_above_hz"] < tr["resonance"]
    assert "compliance found from the log" in err and "none is visible" not in err
    assumed = " ".join(p["drive"]["assumed"])
    assert "shows a compliance" in assumed and f"{comp['resonance_above_hz']:.3g} Hz" in assumed
    assert "hardly excites J" not in err


# ---------------------------------------------------------------- the tie rule, on stubs


def _stub(cutoffs_scores_hw):
    cands = [
        {"cutoff": c, "model": "coulomb-viscous", "load_order": 0, "validation_rmse": s}
        for c, s, _ in cutoffs_scores_hw
    ]
    hw = [h for _, _, h in cutoffs_scores_hw]
    return cands, (lambda i: {"relative": hw[i]})


def test_ties_prefer_the_best_determined_j_and_never_a_clearly_worse_one():
    from fricjax.identify.choice import prefer_identified

    # 2 Hz best by 0.5% but J undetermined; 7.5 Hz tied; 14 Hz 10% worse with the best J
    cands, ident = _stub([(2.0, 1.000, 0.66), (7.5, 1.005, 0.03), (14.0, 1.10, 0.01)])
    no_noise = lambda i: 0.0  # noqa: E731
    assert prefer_identified(cands, 0, cands[0], 0.01, ident, no_noise, set()) == 1
    assert "inertia_relative_halfwidth" not in cands[2]  # not a tie: not looked at
    # the criterion's own noise widens the ties, but never past tie_max (5%)
    big_noise = lambda i: 1.0  # noqa: E731
    assert prefer_identified(cands, 0, cands[0], 0.01, ident, big_noise, set()) == 1
    # an excluded (off-plateau) cutoff is never chosen
    assert prefer_identified(cands, 0, cands[0], 0.01, ident, no_noise, {7.5}) == 0


def test_ties_on_a_compliant_joint_prefer_the_lowest_cutoff_that_determines_j():
    from fricjax.identify.choice import prefer_identified

    cands, ident = _stub([(3.0, 1.0, 0.12), (4.2, 1.004, 0.035), (6.2, 1.002, 0.02)])
    none = lambda i: 0.0  # noqa: E731
    assert prefer_identified(cands, 0, cands[0], 0.01, ident, none, set(), hw_max=0.04) == 1
    assert prefer_identified(cands, 0, cands[0], 0.01, ident, none, set()) == 2  # rigid


def test_paired_noise_of_independent_residuals_is_one_over_root_n():
    """Two independent N(0, s^2) residual series of n rows: var(a^2 - b^2) = 4 s^4, so the
    standard error of the relative RMS difference is sqrt(4 s^4 / n) / (2 s^2) = 1/sqrt(n)
    (the 1% trim shrinks it a little)."""
    from fricjax.identify.choice import paired_noise
    from fricjax.identify.dynamic import effective_samples

    rng = np.random.default_rng(0)
    n = 20000
    a, b = 0.3 * rng.standard_normal((2, n))
    assert paired_noise(a, b, effective_samples) == pytest.approx(1 / np.sqrt(n), rel=0.15)
    assert paired_noise(a, b[:-1], effective_samples) == np.inf
    assert paired_noise(np.full(n, 1e200), b, effective_samples) == np.inf


def test_drive_assumption_says_what_was_found_or_given():
    from fricjax.drivespec import drive_from_log

    t = np.arange(2000) * 1e-3
    q, tau = np.sin(t), np.cos(t)
    notes = " ".join(drive_from_log(t, q, tau)[1])
    assert "a rigid joint (none is visible in the log)" in notes
    notes = " ".join(drive_from_log(t, q, tau, compliance={"resonance_above_hz": 7.455})[1])
    assert "shows a compliance" in notes and "above about 7.46 Hz" in notes
    assert "none is visible" not in notes
    notes = " ".join(drive_from_log(t, q, tau, resonance=35.0)[1])
    assert "35 Hz resonance" in notes and "--resonance" not in notes
