"""`fricjax export-c`: the generated C step equals the JAX step sample by sample.

The observations are a closed-loop run of the built-in joint (reversals, stiction, the drive's
quantization and noise); every controller kind runs over them in JAX (a ``lax.scan`` of its
``step``) and as compiled C (``replay``), and the efforts must agree within 1e-12 relative.
"""

import shutil
import subprocess

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from fricjax.app.cli import main
from fricjax.controllers import TABLE2_PD, controller_for, dob_gains, gains_to_dict, table2_proposed
from fricjax.controllers.feedforward import fuzzy_ff_gains
from fricjax.controllers.presets import table2_dob
from fricjax.export_c import controller_c, export_c
from fricjax.fuzzy import Gaussian, fuzzy_from_stribeck
from fricjax.plant import PositionLoad, paper_joint
from fricjax.reference import paper_reference
from fricjax.simulate import Observation, simulate

CC = shutil.which("cc")
pytestmark = pytest.mark.skipif(CC is None, reason="no C compiler")

JOINT = paper_joint()
ST = JOINT.friction.stribeck
#: Load feed-forwards (fricjax.controllers.load_ff): gravity m g l sin(q + q0) (m g l = 1.3 N m,
#: q0 = 0.4 rad) and a three-harmonic Fourier series.
GRAVITY = PositionLoad((1.3 * np.cos(0.4),), (1.3 * np.sin(0.4),))
FOURIER = PositionLoad((0.5, -0.07, 0.02), (0.2, 0.03, -0.011))
#: Every controller kind and option the exporter handles: (gains, dob_order, reading).
KINDS = {
    "pd": (TABLE2_PD._replace(ff_inertia=0.01), 2, "consistent"),
    "pd_ff_viscous": (TABLE2_PD._replace(ff_inertia=0.01, ff_viscous=0.05), 2, "consistent"),
    "dob2_ff_viscous": (
        dob_gains(100.0, 0.5, 0.01, 0.02, 5.0, ff_inertia=0.01, ff_viscous=0.02, delay=1.0),
        2,
        "consistent",
    ),
    "dob1_nodelay": (dob_gains(3.6, 0.21, 0.01, 0.02, 20.0, ff_inertia=0.01), 1, "consistent"),
    # the observer's f_v on the reference velocity of the command used (observer_ff = 1)
    "dob2_observer_reference_delay": (
        dob_gains(
            100.0,
            0.5,
            0.01,
            0.02,
            5.0,
            ff_inertia=0.01,
            ff_viscous=0.02,
            delay=1.0,
            observer_ff=1.0,
        ),
        2,
        "consistent",
    ),  # fmt: skip
    "dob1_observer_reference_nodelay": (
        dob_gains(3.6, 0.21, 0.01, 0.02, 20.0, ff_inertia=0.01, observer_ff=1.0),
        1,
        "consistent",
    ),
    "dob2": (table2_dob(JOINT), 2, "consistent"),
    "dob3": (table2_dob(JOINT, cutoff=35.0, ff_inertia=0.01), 3, "consistent"),
    "proposed": (table2_proposed(JOINT), 2, "consistent"),
    "proposed_ff_our_e": (table2_proposed(JOINT, ff_inertia=0.01), 2, "consistent_our_e"),
    "proposed_9_nodes": (
        table2_proposed(
            fuzzy_from_stribeck(ST, (-0.5, -0.2, -0.05, -0.01, 0.0, 0.01, 0.05, 0.2, 0.5), 1e4),
            l=np.linspace(-1.0, 0.5, 9),
        ),
        2,
        "consistent",
    ),
    "proposed_gaussian_5": (
        table2_proposed(
            fuzzy_from_stribeck(ST, (-0.3, -0.02, 0.0, 0.02, 0.3), 1e4, Gaussian(0.6)),
            l=np.array([-0.2, -1.0, -3.0, -1.0, 0.2]),
        ),
        2,
        "consistent",
    ),
    "proposed_1_node": (
        table2_proposed(fuzzy_from_stribeck(ST, (0.1,), 1e4), l=np.array([-0.5])),
        2,
        "consistent",
    ),
    "fuzzy_ff": (fuzzy_ff_gains(JOINT), 2, "consistent"),
    # adaptive, with a lead, a delay, order 3 and a clip that binds (theta_max 1.05)
    "fuzzy_ff_adaptive_lead_order3": (
        fuzzy_ff_gains(JOINT, gamma=40.0, theta_max=1.05, lead=0.002, delay=1.0, cutoff=35.0),
        3,
        "consistent",
    ),
    "pd_load_gravity": (TABLE2_PD._replace(ff_inertia=0.01, ff_load=GRAVITY), 2, "consistent"),
    "dob2_load_fourier": (
        table2_dob(JOINT, ff_inertia=0.01)._replace(ff_load=FOURIER),
        2,
        "consistent",
    ),  # fmt: skip
    "proposed_load_gravity": (
        table2_proposed(JOINT, ff_inertia=0.01)._replace(ff_load=GRAVITY),
        2,
        "consistent",
    ),  # fmt: skip
    "fuzzy_ff_load_fourier": (
        fuzzy_ff_gains(JOINT, delay=1.0)._replace(ff_load=FOURIER),
        2,
        "consistent",
    ),  # fmt: skip
    "fuzzy_ff_gaussian_nodelay": (
        fuzzy_ff_gains(
            fuzzy_from_stribeck(ST, (-0.3, -0.02, 0.0, 0.02, 0.3), 1e4, Gaussian(0.6)),
            inertia=0.012,
            delay=0.0,
            gamma=5.0,
        ),
        1,
        "consistent",
    ),
}


@pytest.fixture(scope="module")
def rows():
    """(n, 7) observations t,dt,q,qd,q_ref,qd_ref,qdd_ref of a 1.2 s closed loop."""
    ref = paper_reference(duration=1.2)
    tr = simulate(JOINT, controller_for(TABLE2_PD), TABLE2_PD, ref, key=jax.random.PRNGKey(1))
    n = len(ref.t)
    return np.stack(
        [
            np.asarray(ref.t),
            np.full(n, 1e-3),
            np.asarray(tr.q_meas),
            np.asarray(tr.qd_meas),
            np.asarray(ref.q),
            np.asarray(ref.qd),
            np.asarray(ref.qdd),
        ],
        axis=1,
    )


def jax_efforts(gains, rows, dob_order, reading):
    """The JAX step over the rows: ``init`` on the first row, then ``step`` on every row."""
    c = controller_for(gains, dob_order=dob_order, reading=reading)
    obs = Observation(*(jnp.asarray(rows[:, i]) for i in range(7)))
    first = jax.tree_util.tree_map(lambda x: x[0], obs)

    def body(s, o):
        s, tau, _ = c.step(gains, s, o)
        return s, tau

    return np.asarray(jax.jit(lambda: jax.lax.scan(body, c.init(gains, first), obs)[1])())


def build(tmp_path, files):
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    exe = tmp_path / "replay"
    subprocess.run(
        [CC, "-std=c99", "-O2", "-Wall", "-Wextra", "-pedantic", "-Werror", "-o", str(exe)]
        + [str(tmp_path / "replay.c"), str(tmp_path / "fricjax_controller.c"), "-lm"],
        check=True,
        capture_output=True,
        text=True,
    )
    return exe


def c_efforts(exe, rows):
    text = "\n".join(",".join(repr(float(x)) for x in r) for r in rows) + "\n"
    out = subprocess.run([str(exe)], input=text, capture_output=True, text=True, check=True)
    return np.array([float(x) for x in out.stdout.split()])


@pytest.mark.parametrize("name", list(KINDS))
def test_c_step_equals_jax_step(name, rows, tmp_path):
    gains, order, reading = KINDS[name]
    exe = build(tmp_path, controller_c(gains, dob_order=order, reading=reading))
    tau_c = c_efforts(exe, rows)
    tau_j = jax_efforts(gains, rows, order, reading)
    assert tau_c.shape == tau_j.shape == (len(rows),)
    assert np.all(np.isfinite(tau_j)) and np.ptp(tau_j) > 1e-3  # a real trajectory
    # 1e-12 relative on every sample (relative to the sample, floored at 1e-6 of the peak
    # effort for the samples where the effort crosses zero)
    scale = np.maximum(np.abs(tau_j), 1e-6 * np.max(np.abs(tau_j)))
    rel = np.abs(tau_c - tau_j) / scale
    assert np.max(rel) < 1e-12, (name, float(np.max(rel)), int(np.argmax(rel)))


def test_cli_export_c_and_c_replay_match_fricjax_replay(rows, tmp_path, capsys, monkeypatch):
    """`fricjax export-c` on a tuned file, then the C replay and `fricjax replay` agree."""
    import io
    import json

    gains = KINDS["proposed"][0]
    f = tmp_path / "tuned.json"
    f.write_text(json.dumps({"format": "fricjax.tuned/1", "controller": gains_to_dict(gains)}))
    out = tmp_path / "c"
    assert main(["export-c", str(f), "--out", str(out)]) == 0
    assert "fricjax_controller.c" in capsys.readouterr().out
    exe = build(out, {})
    text = "\n".join(",".join(repr(float(x)) for x in r) for r in rows[:300]) + "\n"
    monkeypatch.setattr("sys.stdin", io.StringIO(text))
    assert main(["replay", str(f)]) == 0
    py = np.array([float(x) for x in capsys.readouterr().out.split()])
    c = c_efforts(exe, rows[:300])
    np.testing.assert_allclose(c, py, rtol=1e-12, atol=1e-12 * np.max(np.abs(py)))


def _replay_case(rows, tmp_path):
    """``(gains, tuned.json path, stdin text)``: the proposed controller's gains in a tuned
    file and 300 replay rows as CSV lines."""
    import json

    gains = KINDS["proposed"][0]
    f = tmp_path / "tuned.json"
    f.write_text(json.dumps({"format": "fricjax.tuned/1", "controller": gains_to_dict(gains)}))
    text = "\n".join(",".join(repr(float(x)) for x in r) for r in rows[:300]) + "\n"
    return gains, f, text


def test_replay_backend_c_and_runner_backend_c_equal_the_jax_step(
    rows, tmp_path, capsys, monkeypatch
):
    """`fricjax replay --backend c` and `Runner(backend="c")`: the exported C step through ctypes,
    the same efforts as the JAX step (to rounding) through the same interface."""
    import io

    from fricjax.runner import Runner

    gains, f, text = _replay_case(rows, tmp_path)
    got = {}
    for backend in ("jax", "c"):
        monkeypatch.setattr("sys.stdin", io.StringIO(text))
        assert main(["replay", str(f), "--backend", backend]) == 0
        got[backend] = np.array([float(x) for x in capsys.readouterr().out.split()])
    scale = np.max(np.abs(got["jax"]))
    np.testing.assert_allclose(got["c"], got["jax"], rtol=1e-12, atol=1e-12 * scale)
    rj, rc = Runner(gains), Runner(gains, backend="c")
    tj = np.array([rj.step_row(x) for x in rows[:300]])
    tc = np.array([rc.step_row(x) for x in rows[:300]])
    np.testing.assert_allclose(tc, tj, rtol=1e-12, atol=1e-12 * scale)
    assert rc.state is None and rc.step_row_checked(np.full(7, np.nan)) is None


def test_replay_backend_c_on_a_pipe_runs_the_exported_program(rows, tmp_path):
    """``fricjax replay --backend c`` with real streams (a pipe) execs the compiled ``replay``
    (``fricjax.export_c.build_replay``): the JAX step's efforts to rounding, and a bad row
    exits 2 naming its line, as the Python loop does."""
    import sys

    gains, f, text = _replay_case(rows, tmp_path)
    out = {}
    for backend in ("jax", "c"):
        argv = [sys.executable, "-m", "fricjax", "replay", str(f), "--backend", backend]
        r = subprocess.run(argv, input=text, capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr
        out[backend] = np.array([float(x) for x in r.stdout.split()])
    scale = np.max(np.abs(out["jax"]))
    np.testing.assert_allclose(out["c"], out["jax"], rtol=1e-12, atol=1e-12 * scale)
    bad = text.replace(text.split("\n")[4], "1,2,3", 1)
    r = subprocess.run(argv, input=bad, capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and "line 5" in r.stderr and len(r.stdout.split()) == 4


def test_c_replay_rejects_a_bad_row(tmp_path):
    exe = build(tmp_path, controller_c(TABLE2_PD))
    r = subprocess.run([str(exe)], input="t,dt,q\n", capture_output=True, text=True)
    assert r.returncode == 2 and "line 1" in r.stderr and "7 numbers" in r.stderr


def test_export_writes_the_three_files(tmp_path):
    paths = export_c(table2_dob(JOINT), tmp_path / "out", dob_order=2)
    assert sorted(p.name for p in paths) == [
        "fricjax_controller.c",
        "fricjax_controller.h",
        "replay.c",
    ]
    src = (tmp_path / "out" / "fricjax_controller.c").read_text()
    assert (
        "malloc" not in src
        and "double y[2];" in (tmp_path / "out" / "fricjax_controller.h").read_text()
    )


@pytest.mark.parametrize("name", ["dob3", "proposed_gaussian_5"])
def test_c_runner_equals_the_jax_step(name, rows):
    """CRunner (the C step through ctypes) behind the Runner's interface."""
    from fricjax.export_c import CRunner

    gains, order, reading = KINDS[name]
    r = CRunner(gains, dob_order=order, reading=reading)
    tau = np.array([r.step(x[0], x[2], x[3], x[4], x[5], x[6], dt=x[1]) for x in rows])
    ref = jax_efforts(gains, rows, order, reading)
    np.testing.assert_allclose(tau, ref, rtol=1e-12, atol=1e-12 * np.max(np.abs(ref)))
