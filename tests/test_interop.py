"""python-control export (fricjax.interop) and the JAX-free JSON readers (fricjax.plainjson)."""

import copy
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from examples import params_dict

from fricjax import interop, plainjson
from fricjax.errors import DataError

ROOT = Path(__file__).resolve().parents[1]
PLAINJSON = ROOT / "fricjax" / "plainjson.py"


@pytest.fixture(scope="module")
def control():
    """python-control, for the tests that build its systems (the numpy-only tests of
    fricjax.plainjson never skip)."""
    return pytest.importorskip("control")


@pytest.fixture(scope="module")
def joint_model():
    from fricjax.controllers import table2_proposed
    from fricjax.plant import paper_joint, total_inertia

    j = paper_joint()
    return table2_proposed(j), float(total_inertia(j))


@pytest.fixture(scope="module")
def controller_file(tmp_path_factory):
    """A controller.json of the built-in joint, as `fricjax synthesize` writes it."""
    from fricjax.design.synthesize import builtin_params, controller_to_json, synthesize_controller
    from fricjax.io import write_json_atomic

    fz, inertia, box = builtin_params()
    res, V, gs = synthesize_controller(fz, inertia, box)
    assert res.verified
    path = tmp_path_factory.mktemp("ctrl") / "controller.json"
    write_json_atomic(path, controller_to_json(res, V, gs, inertia=inertia))
    return path


def _run(code: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
    )


# ------------------------------------------------------------------------------------------
# plainjson: no JAX


def test_plainjson_loads_and_verifies_without_jax(controller_file, tmp_path):
    params = tmp_path / "params.json"
    params.write_text(json.dumps(params_dict()))
    code = f"""
        import importlib.util, sys
        sys.modules["jax"] = None  # as if JAX were not installed: any import of it fails
        spec = importlib.util.spec_from_file_location("plainjson", {str(PLAINJSON)!r})
        pj = importlib.util.module_from_spec(spec); spec.loader.exec_module(pj)
        c = pj.load_controller({str(controller_file)!r})
        r = pj.verify_controller(c)
        p = pj.load_params({str(params)!r})
        assert sys.modules["jax"] is None
        assert not any(m == "fricjax" or m.startswith("fricjax.") or m.startswith("jax")
                       and sys.modules[m] is not None for m in sys.modules), sorted(sys.modules)
        print(r["ok"], c["K"].shape, c["A"].shape, p["fuzzy"]["levels"].tolist())
    """
    out = _run(code)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split()[0] == "True"
    assert "(1, 3)" in out.stdout and "(28, 3, 3)" in out.stdout and "nan" in out.stdout


def test_plainjson_imports_only_numpy():
    code = f"""
        import importlib.util, sys
        spec = importlib.util.spec_from_file_location("plainjson", {str(PLAINJSON)!r})
        pj = importlib.util.module_from_spec(spec); spec.loader.exec_module(pj)
        print("jax" in sys.modules, "fricjax" in sys.modules, "numpy" in sys.modules)
    """
    out = _run(code)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["False", "False", "True"]


def test_plainjson_in_package_uses_fricjax_errors():
    import fricjax.errors

    assert plainjson.DataError is fricjax.errors.DataError
    with pytest.raises(DataError, match=r"params.format: expected 'fricjax.params/1'"):
        plainjson.load_params({"format": "other"})


# ------------------------------------------------------------------------------------------
# plainjson: contents and the certificate check


def test_load_params_matches_fricjax_readers(tmp_path):
    from fricjax.identify import load_params, params_to_fuzzy

    from fricjax.design.synthesize import params_from_json

    d = params_dict()
    path = tmp_path / "params.json"
    path.write_text(json.dumps(d))
    p = plainjson.load_params(path)
    ref = load_params(path)
    fz = params_to_fuzzy(ref)
    np.testing.assert_array_equal(p["fuzzy"]["nodes"], np.asarray(fz.nodes))
    np.testing.assert_array_equal(p["fuzzy"]["alpha"], np.asarray(fz.alpha))
    assert np.isnan(p["fuzzy"]["levels"][1]) and p["fuzzy"]["levels"][2] == 0.07
    assert p["inertia"] == ref["inertia"] and p["stribeck"] == ref["stribeck"]
    assert p["steady_state"]["friction"].shape == (3,)
    fz2, inertia, box = params_from_json(d)
    assert inertia == p["inertia"] and box == (500.0, 0.005)


@pytest.mark.parametrize("drop", ["inertia", "fuzzy", "sigma0"])
def test_load_params_missing_field(drop):
    d = params_dict()
    del d[drop]
    with pytest.raises(DataError, match=rf"params\.{drop}: expected a value"):
        plainjson.load_params(d)


def test_load_errors_are_one_line(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    for src, pat in (
        (tmp_path / "none.json", "existing file"),
        (bad, "valid JSON"),
        (3, "a path or a dict"),
    ):
        with pytest.raises(DataError, match=pat) as err:
            plainjson.load_controller(src)
        assert "\n" not in str(err.value)
    with pytest.raises(DataError, match="controller.vertices"):
        plainjson.load_controller({"K": [[1, 2, 3]], "P": [], "gamma": 1.0, "vertices": []})


def test_load_controller_contents(controller_file):
    from fricjax.design.synthesize import controller_from_json

    raw = json.loads(controller_file.read_text())
    c = plainjson.load_controller(controller_file)
    assert c["A"].shape == (28, 3, 3) and c["B1"].shape == (28, 3, 1)
    assert c["B2"].shape == (28, 3, 1) and c["C1"].shape == (1, 3) and c["D2"].shape == (1, 1)
    np.testing.assert_array_equal(c["K"], np.asarray(raw["K"]))
    g = controller_from_json(raw)
    assert c["controller"]["kind"] == "proposed"
    np.testing.assert_array_equal(c["controller"]["l"], np.asarray(g.l))
    np.testing.assert_array_equal(c["controller"]["fuzzy"]["alpha"], np.asarray(g.fuzzy.alpha))
    assert c["controller"]["k_z"] == g.k_z


def test_verify_agrees_with_lmi_verify_json(controller_file):
    from fricjax.design.lmi import verify_json

    raw = json.loads(controller_file.read_text())
    ref = verify_json(raw)
    mine = plainjson.verify_controller(raw)
    assert ref.ok and mine["ok"], mine["reasons"]
    assert np.all(mine["hinf_below_gamma"])
    np.testing.assert_allclose(mine["pole_radius"], ref.pole_radius, rtol=1e-9)
    np.testing.assert_allclose(mine["p_min_eig"], ref.p_min_eig, rtol=1e-9)
    # tampered certificates: both checks must reject every one
    hinf = float(np.max(ref.hinf))
    cases = {
        "gamma below the true norm": lambda d: d.update(gamma=0.9 * hinf),
        "weaker K": lambda d: d["K"][0].__setitem__(1, 0.01 * d["K"][0][1]),
        "P not positive": lambda d: d.update(P=(-np.asarray(d["P"])).tolist()),
        "NaN K": lambda d: d["K"][0].__setitem__(0, float("nan")),
        "unstable vertex": lambda d: d["vertices"][5]["A"][1].__setitem__(1, 1e5),
        # malformed matrices are reasons, not exceptions (issue 29 item 10)
        "null P": lambda d: d.update(P=None),
        "string P": lambda d: d.update(P="inf"),
        "ragged P": lambda d: d.update(P=[[1.0, 2.0], [3.0]]),
        "ragged A": lambda d: d["vertices"][2].update(A=[[1.0], [2.0, 3.0]]),
    }
    for name, tamper in cases.items():
        d = copy.deepcopy(raw)
        tamper(d)
        if name.split()[0] not in ("null", "string", "ragged"):
            assert not verify_json(d).ok, name
        r = plainjson.verify_controller(d)
        assert not r["ok"] and r["reasons"], name
    d = copy.deepcopy(raw)
    d.update(gamma=0.9 * hinf)
    assert not plainjson.verify_controller(d)["hinf_below_gamma"].all()


def test_hinf_below_brackets_the_norm():
    from fricjax.design.lmi import hinf_norm

    rng = np.random.default_rng(0)
    for _ in range(20):
        n = int(rng.integers(1, 5))
        A = rng.normal(size=(n, n))
        A -= (np.max(np.linalg.eigvals(A).real) + rng.uniform(0.1, 2.0)) * np.eye(n)
        B, C = rng.normal(size=(n, 2)), rng.normal(size=(1, n))
        D = 0.1 * rng.normal(size=(1, 2))
        g = hinf_norm(A, B, C, D)
        assert plainjson.hinf_below(A, B, C, D, 1.01 * g)
        assert not plainjson.hinf_below(A, B, C, D, 0.99 * g)


# ------------------------------------------------------------------------------------------
# interop: StateSpace exports


def _freq(A, B, C, D, w):
    n = A.shape[0]
    return np.array([C @ np.linalg.solve(1j * x * np.eye(n) - A, B) + D for x in w])


def test_vertex_systems_closed_loop(controller_file, control):
    c = plainjson.load_controller(controller_file)
    systems = interop.vertex_systems(controller_file)
    assert len(systems) == 28
    w = np.logspace(-1, 5, 13)
    for i in (0, 13, 27):
        s = systems[i]
        Acl = c["A"][i] + c["B2"][i] @ c["K"]
        np.testing.assert_array_equal(s.A, Acl)
        np.testing.assert_allclose(
            np.sort_complex(s.poles()), np.sort_complex(np.linalg.eigvals(Acl)), rtol=1e-9
        )
        G = _freq(Acl, c["B1"][i], c["C1"] + c["D2"] @ c["K"], c["D1"], w)[:, 0, 0]
        np.testing.assert_allclose(s(1j * w, squeeze=False)[0, 0], G, rtol=1e-8)
        # the certified bound holds on a dense grid
        dense = np.logspace(-2, 6, 400)
        assert np.max(np.abs(s(1j * dense, squeeze=False)[0, 0])) <= c["gamma"]
    assert systems[0].input_labels == ["w"] and systems[0].output_labels == ["zp"]


def test_vertex_systems_open_and_from_vertices(controller_file, control):
    from fricjax.design.lmi import make_vertices

    c = plainjson.load_controller(controller_file)
    V = make_vertices(c["A"], c["B1"], c["B2"], c["C1"], c["D2"], c["D1"])
    opened = interop.vertex_systems(V, closed_loop=False)
    K = c["K"]
    for i in (0, 20):
        s = opened[i]
        assert s.ninputs == 2 and s.noutputs == 4
        # closing u = K X on the state outputs (rows 1:) through the u input (column 1)
        np.testing.assert_array_equal(s.D[1:, 1:], 0.0)
        closed_A = s.A + s.B[:, 1:] @ K @ s.C[1:, :]
        np.testing.assert_array_equal(closed_A, c["A"][i] + c["B2"][i] @ K)
        np.testing.assert_array_equal(s.B[:, :1], c["B1"][i])
        np.testing.assert_array_equal(s.C[:1, :], c["C1"])
        assert s.input_labels == ["w", "u"] and s.output_labels == ["zp", "z_hat", "e", "e_dot"]
    with pytest.raises(ValueError, match="K"):
        interop.vertex_systems(V)  # closed loop needs a K
    from fricjax.errors import ShapeError

    with pytest.raises(ShapeError, match="K: expected shape"):
        interop.vertex_systems(V, K=np.ones(4))


def test_loop_gains_close_to_the_vertex_poles(controller_file, control):
    c = plainjson.load_controller(controller_file)
    L = interop.loop_gains(controller_file)
    for i in (3, 11):
        cl = control.feedback(L[i], 1)
        np.testing.assert_allclose(
            np.sort_complex(cl.poles()),
            np.sort_complex(np.linalg.eigvals(c["A"][i] + c["B2"][i] @ c["K"])),
            rtol=1e-7,
        )
    gm, pm, wg, wp = control.margin(L[3])
    # the phase margin against the frequency response at the gain crossover, computed here
    assert np.isfinite(pm) and 0.0 < pm < 180.0 and np.isfinite(wp) and wp > 0
    Lw = complex(L[3](1j * wp))
    assert abs(Lw) == pytest.approx(1.0, rel=1e-6)
    assert (180.0 + np.degrees(np.angle(Lw))) % 360.0 == pytest.approx(pm, abs=1e-6)


def test_local_plant_transfer_function(joint_model, control):
    g, J = joint_model
    fz = g.fuzzy
    w = np.logspace(-1, 5, 25)
    s = 1j * w
    for i in range(len(fz.nodes)):
        a = float(fz.alpha[i])
        expected = 1.0 / (J * s**2 + fz.d0 * s + fz.sigma0 * s / (s - a))
        np.testing.assert_allclose(
            interop.local_plant(fz, J, i)(s, squeeze=False)[0, 0], expected, rtol=1e-9
        )


@pytest.mark.parametrize("reading", ["consistent", "b2_sign"])
def test_precompensated_model(joint_model, reading, control):
    """Against the transfer function solved by hand from eq. 1, 9, 10, 11 in the s-domain."""
    from fricjax.controllers import READINGS
    from fricjax.design.loop_model import fuzzy_plant_matrix, state_feedback_gain

    g, J = joint_model
    rd = READINGS[reading]
    fz = g.fuzzy
    ds, dd = 300.0, 0.004
    s = 1j * np.logspace(-1, 5, 25)
    for i in range(len(fz.nodes)):
        a, l = float(fz.alpha[i]), float(g.l[i])
        kap, kapp = float(g.kappa[i]), float(g.kappa_prime[i])
        s0, lam = float(fz.sigma0), float(g.lam)
        # z = s q/(s-a); z_hat = (s_k kap q + s q + s_l l u)/(s-a);
        # J s^2 q = 2 lam u + s_k kapp q + s0 z_hat + d0 s q - (s0+ds) z - (d0+dd) s q
        lhs = (
            J * s**2
            - rd.s_k * kapp
            - s0 * (rd.s_k * kap + s) / (s - a)
            + (s0 + ds) * s / (s - a)
            + dd * s
        )
        rhs = 2 * lam + s0 * rd.s_l * l / (s - a)
        sys_ = interop.precompensated_local_model(g, J, i, dsigma0=ds, dd0=dd, reading=reading)
        np.testing.assert_allclose(sys_(s, squeeze=False)[0, 0], rhs / lhs, rtol=1e-7)
        A, B, _ = interop.precompensated_matrices(g, J, i, dsigma0=ds, dd0=dd, reading=reading)
        K4 = np.hstack([[[0.0]], state_feedback_gain(g, reading)])
        np.testing.assert_allclose(
            A + B @ K4, fuzzy_plant_matrix(g, J, i, ds, dd, reading), rtol=1e-12, atol=1e-12
        )


def test_missing_control_names_the_extra():
    code = """
        import sys
        sys.modules["control"] = None
        import fricjax.interop as io
        try:
            io.require_control()
        except ImportError as err:
            print(err)
    """
    out = _run(code)
    assert out.returncode == 0, out.stderr
    assert "pip install fricjax[interop]" in out.stdout
    assert len(out.stdout.strip().splitlines()) == 1
