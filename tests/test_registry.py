"""One registry of controller kinds: a kind registered once is found everywhere.

A toy kind (a PD whose command carries a constant offset, with its own gains type) is
registered in a fixture and looked for in every consumer: the JSON form (serialize round trip,
formats' gains schema), validation, the controller that runs it, the sampled model and its
certificate, the tuner's coordinates, the C export, the runner's presets, the CLI's ``--kind``
choices and the generated docs. The built-in kinds' JSON forms are checked against the pure-data
schemas of fricjax.formats, and fuzzy_ff's sampled model against jacfwd of the simulator's period.
"""

from __future__ import annotations

import functools
import math
import shutil
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from fricjax import formats
from fricjax.controllers import TABLE2_PD, registry
from fricjax.controllers.pd_control import PDGains, pd_lti
from fricjax.controllers.registry import CKind, Kind
from fricjax.errors import FricjaxTypeError, ParameterError
from fricjax.plant import paper_joint
from fricjax.simulate import Controller

DT = 1e-3


class ToyGains(NamedTuple):
    kp: float  # [N m/rad]
    kd: float  # [N m s/rad]
    offset: float = 0.0  # constant torque added to the command [N m]


@functools.cache
def toy_controller() -> Controller:
    def init(gains, obs0):
        return ()

    def step(gains, state, obs):
        e = obs.q - obs.q_ref
        return state, -gains.kp * e - gains.kd * (obs.qd - obs.qd_ref) + gains.offset, ()

    return Controller(init, step)


def toy_validate(g, *, dt=1e-3):
    for f in g._fields:
        if not math.isfinite(float(getattr(g, f))):
            raise ParameterError(f"{f}: expected finite values, got {getattr(g, f)}; fix it")


def toy_from_dict(d, *, dt=1e-3):
    g = ToyGains(float(d["kp"]), float(d["kd"]), float(d.get("offset", 0.0)))
    toy_validate(g, dt=dt)
    return g


def toy_c(g, order=2, reading="consistent"):
    consts = (("KP", g.kp), ("KD", g.kd), ("OFFSET", g.offset))
    step = "    (void)s;\n    const double e = o->q - o->q_ref;\n"
    step += "    return -KP * e - KD * (o->qd - o->qd_ref) + OFFSET;\n"
    return CKind("toy", (), consts, "    (void)s;\n    (void)o;\n", step)


TOY = Kind(
    name="toy",
    gains=ToyGains,
    units={"kp": "N m/rad", "kd": "N m s/rad", "offset": "N m"},
    doc="a PD with a constant offset (tests/test_registry.py)",
    controller=lambda order=2, reading="consistent": toy_controller(),
    to_dict=lambda g, order=None: {"kind": "toy", **{f: float(getattr(g, f)) for f in g._fields}},
    from_dict=toy_from_dict,
    validate=toy_validate,
    schema={"fields": {"kp": "num", "kd": "num"}, "optional": {"offset": "num"}},
    preset=lambda n: ToyGains(3.6, 0.21, 0.0),
    tuned=lambda g: (("kp", "log"), ("kd", "log")),
    tunable=("kp", "kd", "offset"),
    feedback=("kp", "kd"),
    lti=pd_lti,  # the offset is exogenous: the loop is the PD's
    c_step=toy_c,
)


@pytest.fixture
def toy():
    registry.register(TOY)
    yield TOY
    registry.unregister("toy")
    assert "toy" not in registry.names() and "toy" not in formats.GAINS


def test_registry_lists_the_builtin_kinds_with_every_part():
    assert registry.names()[:4] == ("pd", "dob", "proposed", "fuzzy_ff")
    for name in ("pd", "dob", "proposed", "fuzzy_ff"):
        assert name in registry.names("lti", "c_step", "preset", "tuned", "feedback"), name
    with pytest.raises(ParameterError, match="kind: expected a controller kind"):
        registry.get("nope")
    with pytest.raises(FricjaxTypeError, match="PDGains or DOBGains"):
        registry.kind_of(object())
    with pytest.raises(ParameterError, match="not registered yet"):
        registry.register(registry.get("pd"))


@pytest.mark.parametrize("name", ["pd", "dob", "proposed", "fuzzy_ff"])
def test_json_form_names_the_fields_of_the_pure_data_schema(name):
    """formats.GAINS is pure data (numpy/stdlib only): each kind's schema *is* that entry, and
    its JSON form writes every required field and nothing the schema does not know."""
    from fricjax.controllers.presets import nominal_of

    k = registry.get(name)
    assert k.schema is formats.GAINS[name] and k.feedback is k.schema["feedback"]
    d = k.to_dict(k.preset(nominal_of(paper_joint())), 2)
    keys = set(d) - {"kind"}
    assert set(k.schema["fields"]) <= keys
    assert keys <= set(k.schema["fields"]) | set(k.schema["optional"])
    formats.check("gains", d, "gains")  # the schema accepts what the kind writes
    assert set(k.units) == set(k.gains._fields)  # a unit for every field


def test_toy_kind_is_found_everywhere(toy, tmp_path):
    from fricjax.tune.coordinates import DEFAULT_PARAMS, default_params, layout, unpack

    from fricjax.app._docs import _kinds_table
    from fricjax.app.cli import build_parser
    from fricjax.controllers import controller_for, gains_from_dict, gains_to_dict, validate_gains
    from fricjax.design.sampled_certificate import certify_sampled
    from fricjax.design.sampled_model import KINDS, kind_of
    from fricjax.reference import paper_reference
    from fricjax.runner import NAMES, Runner
    from fricjax.simulate import simulate

    g = ToyGains(5.0, 0.3, 0.01)
    # JSON: round trip, formats' schema, a missing field refused
    d = gains_to_dict(g)
    assert d == {"kind": "toy", "kp": 5.0, "kd": 0.3, "offset": 0.01}
    assert gains_from_dict(d) == g
    formats.check("gains", d, "gains")
    assert formats.GAINS["toy"]["feedback"] == ("kp", "kd")  # plainjson's check of sampled.K
    with pytest.raises(ParameterError, match="kd"):
        gains_from_dict({"kind": "toy", "kp": 1.0})
    with pytest.raises(formats.DataError, match="kd"):
        formats.check("gains", {"kind": "toy", "kp": 1.0}, "gains")
    # validation
    with pytest.raises(ParameterError, match="offset"):
        validate_gains(g._replace(offset=float("nan")))
    # the controller runs in the simulator
    ref = paper_reference(duration=0.3)
    tr = simulate(paper_joint(), controller_for(g), g, ref)
    tr_pd = simulate(paper_joint(), controller_for(TABLE2_PD), PDGains(5.0, 0.3), ref)
    assert np.all(np.isfinite(tr.q)) and float(tr.tau_cmd[5] - tr_pd.tau_cmd[5]) != 0.0
    # the sampled model and its certificate: the PD's loop (the offset is exogenous)
    assert "toy" in KINDS and kind_of(g) == "toy"
    j = paper_joint()
    box = {"inertia": 0.2}
    c_toy = certify_sampled("toy", g, j, box)
    c_pd = certify_sampled("pd", PDGains(5.0, 0.3), j, box)
    np.testing.assert_allclose(c_toy.rho, c_pd.rho, rtol=1e-12)
    # the tuner's coordinates
    assert DEFAULT_PARAMS[ToyGains] == default_params(g)
    lay = layout(g, default_params(g))
    assert lay.names == ("kp", "kd")
    assert unpack(g, lay, jnp.array([0.0, math.log(2.0)])).kd == pytest.approx(0.6)
    # the runner (JAX step) and its presets
    assert "toy" in NAMES
    r = Runner(g)
    assert r.step(0.0, 0.001, 0.0, 0.0, 0.0, 0.0) == pytest.approx(-5.0 * 0.001 + 0.01)
    # the CLI's --kind / --controller choices
    parser = build_parser()
    subs = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    for cmd, flag in (
        ("tune", "--kind"),
        ("synthesize", "--kind"),
        ("replay", "--controller"),
        ("export-c", "--controller"),
    ):
        act = next(a for a in subs.choices[cmd]._actions if flag in a.option_strings)
        assert "toy" in act.choices, cmd
    # the generated docs
    assert any(row.startswith("| `toy` |") for row in _kinds_table())
    # export-c: compiled, equal to the JAX step
    if shutil.which("cc") is None:
        pytest.skip("no C compiler")  # reason: the toy kind's C step needs one to compile
    from fricjax.export_c import CRunner

    cr = CRunner(g)
    rows = [(k * DT, 0.001 * k, 0.01 * k, 0.0, 0.02, 0.0) for k in range(5)]
    rj = Runner(g)
    for x in rows:
        assert cr.step(*x) == pytest.approx(rj.step(*x), rel=1e-12, abs=1e-15)


def test_unregistered_type_is_refused_by_every_consumer():
    from fricjax.controllers import gains_to_dict, validate_gains
    from fricjax.export_c import controller_c

    g = ToyGains(1.0, 0.1)
    for fn in (gains_to_dict, validate_gains, controller_c):
        with pytest.raises(FricjaxTypeError, match="ToyGains"):
            fn(g)
    with pytest.raises(ParameterError, match="gains.kind"):
        from fricjax.controllers import gains_from_dict

        gains_from_dict({"kind": "toy", "kp": 1.0, "kd": 0.1})


# --- fuzzy_ff as a first-class kind ----------------------------------------------------------


def test_fuzzy_ff_presets_and_tuned_fields():
    from fricjax.tune.coordinates import default_params

    from fricjax.controllers.feedforward import FuzzyFFGains, fuzzy_ff_gains

    g = fuzzy_ff_gains(paper_joint())
    assert [p.field for p in default_params(g)] == ["k_p", "k_d", "cutoff", "ff_inertia"]
    ga = g._replace(gamma=20.0)
    assert [p.field for p in default_params(ga)][-2:] == ["theta", "gamma"]
    assert all(p.transform == "log" for p in default_params(ga))
    # the runner's presets of a params file include it
    from fricjax.controllers.serialize import fuzzy_to_dict
    from fricjax.runner import presets_from_params

    fz = g.fuzzy
    params = {
        "format": "fricjax.params/1",
        "inertia": 0.01,
        "bias": 0.0,
        "stribeck": {"fv": 0.002},
        "sigma0": float(fz.sigma0),
        "fuzzy": fuzzy_to_dict(fz),
    }
    pre = presets_from_params(params)
    assert set(pre) == {"pd", "dob", "proposed", "fuzzy_ff"}
    assert isinstance(pre["fuzzy_ff"], FuzzyFFGains) and pre["fuzzy_ff"].inertia == 0.01
    # replay / export-c: the file's fuzzy_ff, its residual DOB's delay set to the loop's
    from fricjax.controllers import gains_to_dict
    from fricjax.runner import load_gains

    assert g.delay == 1.0 and load_gains(gains_to_dict(g), delay=0.0).delay == 0.0
    assert load_gains(params, "fuzzy_ff", delay=0.0).delay == 0.0


def test_fuzzy_ff_sampled_model_is_the_residual_dob_and_the_certificate_takes_it():
    """The feed-forward is exogenous along a node's motion: the loop is a DOB with f_v = 0 (its
    spectral radii equal that DOB's at every vertex, an eigvals check), and the sampled
    certificate and the synthesis' outer loop take the kind."""
    from fricjax.controllers.dob_control import DOBGains
    from fricjax.controllers.feedforward import fuzzy_ff_gains
    from fricjax.design.lmi_sampled import outer_grid
    from fricjax.design.sampled_certificate import certify_sampled

    j = paper_joint()
    g = fuzzy_ff_gains(j, k_p=60.0, k_d=0.5, cutoff=10.0)
    box = {"inertia": 0.2, "coulomb": 0.2}
    c = certify_sampled("fuzzy_ff", g, j, box)
    dob = DOBGains(60.0, 0.5, g.inertia, 0.0, 10.0, 0.0, g.delay, 0.0)
    c_dob = certify_sampled("dob", dob, j, box, exclude=tuple(c.excluded_nodes))
    np.testing.assert_allclose(c.rho, c_dob.rho, rtol=1e-12)
    assert c.rho.size > 7 and np.all(np.isfinite(c.rho))
    assert [x.cutoff for x in outer_grid("fuzzy_ff", g)] == [5.0, 10.0, 20.0, 40.0, 80.0]


def test_fuzzy_ff_adaptation_adds_a_mode_at_one():
    """With the adaptation linearized (``adaptation=True``) every moving node's closed loop gets
    one eigenvalue at exactly 1 (theta and the observer share a constant residual) and the
    other eigenvalues move; at v = 0 the scale is decoupled and left out."""
    from fricjax.controllers.feedforward import fuzzy_ff_gains, fuzzy_ff_lti
    from fricjax.design.sampled_model import KINDS, sampled_model

    j = paper_joint()
    g = fuzzy_ff_gains(j, gamma=40.0)
    K = KINDS["fuzzy_ff"].to_K(g)
    assert fuzzy_ff_lti(g, 0.0, DT, 2, adaptation=True).names == fuzzy_ff_lti(g, 0.0, DT).names
    for v in (0.1, 0.5):
        lti_a = fuzzy_ff_lti(g, v, DT, 2, adaptation=True)
        assert lti_a.names[-1] == "theta"
        ea = np.linalg.eigvals(sampled_model(j, lti_a, v, DT).closed(K))
        ef = np.linalg.eigvals(sampled_model(j, fuzzy_ff_lti(g, v, DT), v, DT).closed(K))
        assert np.min(np.abs(ea - 1.0)) < 1e-9
        assert np.min(np.abs(ef - 1.0)) > 1e-3
        assert len(ea) == len(ef) + 1


def _fuzzy_ff_jacobian(j, g, v, substeps):
    """jacfwd of one simulated period at the node's steady motion (the controller's fuzzy
    model at its own steady state on the reference velocity ``v``)."""
    from fricjax.controllers.feedforward import fuzzy_ff
    from fricjax.design.sampled_model import friction_linear, period_map
    from fricjax.friction import steady_state
    from fricjax.plant import PlantState
    from fricjax.simulate import Observation

    ctrl = fuzzy_ff(2)
    fl = friction_linear(j.friction, v, DT, quasi_static=False)
    z0 = v / fl.r if fl.r > 0 else 0.0
    F = float(steady_state(j.friction, v))
    obs0 = Observation(0.0, jnp.asarray(DT), 0.0, v, 0.0, v, 0.0)
    carry = (PlantState(0.0, v, z0, 0.0, v), -v * DT, v, F, F, ctrl.init(g, obs0))
    carry = jax.tree_util.tree_map(lambda x: jnp.asarray(x, float), carry)
    flat, unflat = jax.flatten_util.ravel_pytree(carry)
    step = period_map(j, ctrl, g, dt=DT, substeps=substeps)
    row = tuple(jnp.asarray(x, float) for x in (0.0, 0.0, v, 0.0, 0.0, 0.0))

    def f(x):
        return jax.flatten_util.ravel_pytree(step(unflat(x), row)[0])[0]

    return np.asarray(jax.jacfwd(f)(flat))


def test_fuzzy_ff_matrices_equal_jacfwd_of_the_simulated_period():
    """A + B K C of fuzzy_ff against jacfwd of the simulator's own period at a moving node:
    restricted to the loop's states (the fuzzy model's z, theta and the stored feed-forwards
    f1, f2 are driven by the reference alone, so their deviations stay 0 and the residual
    commands r = tau - F_ff are the stored commands), equal up to the integration error."""
    import jax.flatten_util  # noqa: F401

    from fricjax.controllers.feedforward import fuzzy_ff_gains, fuzzy_ff_lti
    from fricjax.design.sampled_model import KINDS, sampled_model

    j = paper_joint(ripple_amplitude=0.0)
    g = fuzzy_ff_gains(j, k_p=60.0, k_d=0.5, cutoff=10.0)
    v = 0.1
    m = sampled_model(j, fuzzy_ff_lti(g, v, DT), v, DT, quasi_static=False, encoder_noise=False)
    M = m.closed(KINDS["fuzzy_ff"].to_K(g))
    plant = ["q", "qd", "z", "q_link", "qd_link", "q_prev", "vf_prev", "tau_prev", "tau_m"]
    ctrl = ["c:zff", "c:theta", "c:y1", "c:y2", "c:vlp", "c:r1", "c:r2", "c:f1", "c:f2"]
    carry = plant + ctrl
    keep = [nm for nm in carry if nm in m.names]
    assert set(m.names) == set(keep)  # every model state is a carry state
    ic = [carry.index(nm) for nm in keep]
    im = [m.names.index(nm) for nm in keep]
    Mm = M[np.ix_(im, im)]
    scale = np.abs(Mm).max()
    Jac = _fuzzy_ff_jacobian(j, g, v, 160)[np.ix_(ic, ic)]
    assert np.abs(Jac - Mm).max() / scale < 5e-6


def test_dob_observer_ff_json_round_trip_schema_and_refusals():
    """The DOB's observer_ff: JSON by name, through the pure-data schema and back; a bad name
    or value is one line naming the field; the default (absent) is the measured velocity."""
    from fricjax.controllers import dob_gains, gains_from_dict, gains_to_dict

    g = dob_gains(100.0, 0.5, 0.01, 0.02, 5.0, ff_inertia=0.01, delay=1.0, observer_ff=1.0)
    d = gains_to_dict(g)
    assert d["observer_ff"] == "reference"
    formats.check("gains", d, "gains")
    with pytest.raises(ParameterError, match="observer_ff"):
        formats.check("gains", {**d, "observer_ff": "both"}, "gains", error=ParameterError)
    back = gains_from_dict(d)
    assert back == g and float(back.observer_ff) == 1.0
    old = {k: v for k, v in d.items() if k != "observer_ff"}  # a file written before it
    assert float(gains_from_dict(old).observer_ff) == 0.0
    assert gains_to_dict(gains_from_dict(old))["observer_ff"] == "measured"
    with pytest.raises(ParameterError, match="^observer_ff: expected one of"):
        gains_from_dict({**d, "observer_ff": "both"})
    with pytest.raises(ParameterError, match="^observer_ff: expected 0"):
        dob_gains(100.0, 0.5, 0.01, 0.02, 5.0, observer_ff=0.5)


def test_dob_observer_reference_lti_has_no_measured_term():
    """observer_ff = 1: the observer's first stage takes the command used less the exogenous
    J_n qdd_ref + f_v qd_ref, so its row has no velocity input and no vlp state; every other
    entry is the measured observer's (tests/test_sampled.py checks it against jacfwd)."""
    from fricjax.controllers import dob_gains
    from fricjax.controllers.dob_control import dob_lti

    g = dob_gains(100.0, 0.5, 0.01, 0.02, 5.0, delay=1.0)
    ref = dob_lti(g._replace(observer_ff=1.0), 0.1, DT)
    meas = dob_lti(g, 0.1, DT)
    iv = ref.names.index("vlp")
    assert np.all(ref.Bcy[0] == 0.0) and ref.Ac[0, iv] == 0.0
    assert meas.Bcy[0, 1] != 0.0 and meas.Ac[0, iv] != 0.0
    A, B = ref.Ac.copy(), ref.Bcy.copy()
    A[0, iv], B[0] = meas.Ac[0, iv], meas.Bcy[0]
    np.testing.assert_array_equal(A, meas.Ac)
    np.testing.assert_array_equal(B, meas.Bcy)
