"""Monte Carlo sweeps (fricjax.sweep): specs, sampling, evaluation, sharding, outputs."""

from __future__ import annotations

import json
import math
import os
import socket
import subprocess
import sys
import textwrap
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats

from fricjax import sweep as sw
from fricjax.controllers import TABLE2_PD, PDGains, dob, dob_gains, pd, proposed, table2_proposed
from fricjax.errors import SpecError
from fricjax.plant import paper_joint, total_inertia
from fricjax.reference import paper_reference
from fricjax.simulate import simulate

ROOT = Path(__file__).resolve().parents[1]
DURATION = 0.3  # scored seconds after the 0.5 s warm-up: short runs, same code path


def _controllers():
    j = paper_joint()
    return {
        "pd": (pd(), TABLE2_PD),
        "dob": (dob(), dob_gains(3.6, 0.21, total_inertia(j), 0.02, 20.0, delay=1.0)),
        "proposed": (proposed(), table2_proposed(j)),
    }


@pytest.fixture(scope="module")
def small():
    """Six samples of the default spec, all three controllers, chunks of 4 (last one padded)."""
    return sw.run_sweep(_controllers(), 6, seed=3, duration=DURATION, chunk=4, progress=False)


# ---------------------------------------------------------------- spec validation (no compile)


@pytest.mark.parametrize(
    "spec, needle",
    [
        ({"inertai": sw.relative(0.2)}, "inertai"),
        ({"inertia": sw.normal(0.002)}, "spec.parameters.inertia"),  # 0.004 - 3 * 0.002 < 0
        ({"inertia": sw.uniform(-0.001, 0.005)}, "spec.parameters.inertia"),
        ({"inertia": sw.uniform(0.0, 0.005)}, "spec.parameters.inertia"),  # inertia 0 not physical
        ({"sigma0": sw.relative(1.0)}, "spec.parameters.sigma0"),
        ({"coulomb": sw.uniform(0.05, 0.03)}, "low <= high"),
        ({"payload": sw.relative(0.2)}, "non-zero nominal"),
        ({"viscous": sw.relative(0.1), "sigma2": sw.relative(0.1)}, "the same field"),
    ],
)
def test_bad_spec_raises_before_running(spec, needle):
    with pytest.raises(SpecError, match=needle) as err:
        sw.run_sweep({"pd": (pd(), TABLE2_PD)}, 4, sw.Spec(spec), progress=False)
    assert "\n" not in str(err.value)


def test_bad_counts_and_json_raise():
    with pytest.raises(SpecError, match="n_samples"):
        sw.run_sweep({"pd": (pd(), TABLE2_PD)}, 0, progress=False)
    with pytest.raises(SpecError, match="seed"):
        sw.run_sweep({"pd": (pd(), TABLE2_PD)}, 2, seed=-1, progress=False)
    with pytest.raises(SpecError, match="link_inertia"):  # a rigid joint has no link inertia
        sw.validate_spec(
            sw.Spec({"link_inertia": sw.relative(0.1)}), paper_joint(transmission=None)
        )
    with pytest.raises(SpecError, match="ref_frequency"):  # only the paper reference scales f
        sw.validate_spec(sw.Spec({"ref_frequency": sw.relative(0.1)}), paper_joint(), paper=False)
    with pytest.raises(SpecError, match="spec.parameters.inertia"):
        sw.spec_from_json({"parameters": {"inertia": {"dist": "gauss", "std": 1}}})
    with pytest.raises(SpecError, match="parameters"):
        sw.spec_from_json({"inertia": 0.2})


def test_drawn_combination_checked_against_substep():
    # Each support is physical, but a small inertia with a large sigma1 makes the bristle mode
    # too fast for a 0.1 ms plant step: caught on the drawn joints, before any simulation.
    spec = sw.Spec({"inertia": sw.uniform(2e-4, 4e-4), "sigma1": sw.uniform(20.0, 30.0)})
    with pytest.raises(SpecError, match="substeps"):
        sw.run_sweep({"pd": (pd(), TABLE2_PD)}, 3, spec, progress=False)


def test_spec_json_round_trip():
    d = {
        "parameters": {
            "inertia": 0.2,
            "coulomb": {"dist": "uniform", "low": 0.03, "high": 0.06},
            "sigma0": {"dist": "lognormal", "sigma": 0.3},
            "bias": {"dist": "normal", "mean": 0.0, "std": 0.01},
        },
        "t0": 0.5,
    }
    spec = sw.spec_from_json(d)
    assert spec.parameters["inertia"] == sw.relative(0.2)
    assert sw.spec_from_json(sw.spec_to_json(spec)) == spec
    assert json.loads(json.dumps(sw.spec_to_json(spec)))["parameters"]["coulomb"]["low"] == 0.03


# ---------------------------------------------------------------- sampling


def test_samples_do_not_depend_on_n_or_offset():
    spec = sw.default_spec()
    a = sw.draw_samples(spec, 10, seed=7)
    assert np.array_equal(a[:4], sw.draw_samples(spec, 4, seed=7))
    assert np.array_equal(a[6:], sw.draw_samples(spec, 4, seed=7, start=6))
    assert not np.array_equal(a, sw.draw_samples(spec, 10, seed=8))
    # adding a parameter to the spec leaves the others' draws unchanged
    wider = sw.Spec({**spec.parameters, "bias": sw.uniform(-0.01, 0.01)})
    names = sw.validate_spec(wider, paper_joint()).names
    b = sw.draw_samples(wider, 10, seed=7)
    keep = [names.index(n) for n in sw.validate_spec(spec, paper_joint()).names]
    assert np.array_equal(b[:, keep], a)


def test_distributions_match_scipy():
    spec = sw.Spec(
        {
            "inertia": sw.relative(0.2),
            "sigma0": sw.lognormal(0.3, truncate=2.0),
            "bias": sw.normal(0.01, mean=0.0, truncate=2.5),
            "coulomb": sw.uniform(0.03, 0.06),
        }
    )
    x = sw.draw_samples(spec, 20000, seed=1)
    names = sw.validate_spec(spec, paper_joint()).names
    col = {n: x[:, k] for k, n in enumerate(names)}
    ks = lambda data, dist: stats.kstest(data, dist.cdf).pvalue  # noqa: E731
    assert ks(col["inertia"], stats.uniform(0.004 * 0.8, 0.004 * 0.4)) > 1e-3
    assert ks(col["coulomb"], stats.uniform(0.03, 0.03)) > 1e-3
    assert ks(col["bias"], stats.truncnorm(-2.5, 2.5, loc=0.0, scale=0.01)) > 1e-3
    assert (
        ks(np.log(col["sigma0"]), stats.truncnorm(-2.0, 2.0, loc=math.log(1e4), scale=0.3)) > 1e-3
    )
    assert col["bias"].min() >= -0.025 and col["bias"].max() <= 0.025


def test_perturb_keeps_asymmetry_and_adds_payload():
    j = paper_joint()
    st = j.friction.stribeck._replace(fc_pos=0.04, fc_neg=0.06)
    j = j._replace(friction=j.friction._replace(stribeck=st))
    p = sw.perturb(j, {"coulomb": 0.1, "payload": 0.001, "sigma2": 0.03, "encoder_counts": 4096.0})
    assert np.isclose(p.friction.stribeck.fc_pos, 0.08)
    assert np.isclose(p.friction.stribeck.fc_neg, 0.12)
    assert np.isclose(p.transmission.link_inertia, j.transmission.link_inertia + 0.001)
    assert p.friction.stribeck.fv == 0.03 and p.sensor.counts_per_rev == 4096.0
    assert p.inertia == j.inertia


def test_paper_reference_frequency_scaling_matches_builder():
    ref = paper_reference(f=0.13, duration=2.0)
    q, qd, qdd = sw._paper_reference_jnp(jnp.asarray(ref.t), 0.13, 1.5, 0.5)
    for a, b in ((q, ref.q), (qd, ref.qd), (qdd, ref.qdd)):
        np.testing.assert_allclose(np.asarray(a), 1.5 * b, rtol=1e-12, atol=1e-12)


# ---------------------------------------------------------------- evaluation


@pytest.mark.slow
def test_sweep_equals_direct_simulation(small):
    """Brute force: rebuild samples 0 and 5 by hand and simulate each controller directly."""
    assert small.metrics.rms.shape == (6, 3) and small.params.shape == (6, 11)
    ref = paper_reference(duration=DURATION)
    ctrls = _controllers()
    for i in (0, 5):
        values = dict(zip(small.names, small.params[i]))
        joint = sw.perturb(paper_joint(), values)
        key = jax.random.fold_in(jax.random.fold_in(jax.random.PRNGKey(3), i), sw._NOISE_STREAM)
        for k, name in enumerate(small.controllers):
            c, g = ctrls[name]
            traj = simulate(joint, c, g, ref, key=key)
            want = sw.run_metrics(traj, 0.5)
            for f in ("rms", "max_error", "peak_torque", "chatter", "saturated_fraction"):
                np.testing.assert_allclose(
                    getattr(small.metrics, f)[i, k],
                    getattr(want, f),
                    rtol=1e-10,
                    err_msg=f"{name} {f} sample {i}",
                )
            assert small.metrics.status[i, k] == int(want.status)
    assert np.all(np.isfinite(small.metrics.rms))
    # the perturbed joints differ, so the errors do
    assert np.ptp(small.metrics.rms[:, 0]) > 0


def test_results_do_not_depend_on_n_or_chunking(small):
    # Same compiled chunk, different N (the last chunk padded differently): sample i is the
    # same run either way.
    more = sw.run_sweep(_controllers(), 9, seed=3, duration=DURATION, chunk=4, progress=False)
    for f in sw.RunMetrics._fields:
        assert np.array_equal(getattr(more.metrics, f)[:6], getattr(small.metrics, f)), f
    assert np.array_equal(more.params[:6], small.params)


@pytest.mark.slow
def test_results_do_not_depend_on_chunk_size(small):
    # other chunk sizes (the runner rounds a chunk up to full vector lanes on every device):
    # samples sit at other batch positions
    wide = sw.run_sweep(_controllers(), 40, seed=3, duration=DURATION, chunk=32, progress=False)
    assert wide.timing["chunk"] == 32 and small.timing["chunk"] < 32
    for f in sw.RunMetrics._fields:
        assert np.array_equal(getattr(wide.metrics, f)[:6], getattr(small.metrics, f)), f


def test_divergent_samples_are_flagged_not_raised():
    # No torque limit and a large derivative gain behind a one-sample delay: the light joints
    # of this spec are unstable, the heavy ones are not.
    joint = paper_joint(torque_limit=math.inf)
    spec = sw.Spec({"inertia": sw.uniform(1.5e-3, 8e-3)})
    r = sw.run_sweep(
        {"pd": (pd(), PDGains(3.6, 2.5))}, 8, spec, joint=joint, duration=DURATION, progress=False
    )
    st = r.metrics.status[:, 0]
    assert (st == sw.DIVERGED).any() and (st != sw.DIVERGED).any()
    assert np.all(np.isinf(r.metrics.rms[st == sw.DIVERGED, 0]))
    assert np.all(np.isfinite(r.metrics.rms[st != sw.DIVERGED, 0]))
    light = r.params[st == sw.DIVERGED, 0].max()
    assert light < r.params[st != sw.DIVERGED, 0].max()
    s = sw.summarize(r)
    assert s["controllers"]["pd"]["diverged_fraction"] == np.mean(st == sw.DIVERGED)


# ---------------------------------------------------------------- summary and files


def test_summary_and_outputs(small, tmp_path):
    s = sw.write_outputs(small, tmp_path / "out")
    files = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert files == ["samples.csv", "summary.json", "sweep.png"]
    on_disk = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert set(on_disk["controllers"]) == {"pd", "dob", "proposed"}
    rms = small.metrics.rms
    assert on_disk["controllers"]["pd"]["rms_median"] == pytest.approx(np.median(rms[:, 0]))
    assert on_disk["controllers"]["dob"]["rms_p95"] == pytest.approx(np.quantile(rms[:, 1], 0.95))
    assert on_disk["p_proposed_beats_dob"] == pytest.approx(np.mean(rms[:, 2] < rms[:, 1]))
    assert on_disk["n_samples"] == 6 and on_disk["seed"] == 3
    assert on_disk["spec"] == sw.spec_to_json(sw.default_spec())
    assert s["p_lower_rms"]["pd<dob"] == pytest.approx(np.mean(rms[:, 0] < rms[:, 1]))
    lines = (tmp_path / "out" / "samples.csv").read_text().splitlines()
    assert len(lines) == 7
    header = lines[0].split(",")
    assert header[:2] == ["sample", "inertia"] and "proposed_status" in header
    row = dict(zip(header, lines[3].split(",")))
    assert float(row["dob_rms"]) == rms[2, 1]


def test_spearman_and_wilson():
    x = np.arange(10.0)
    assert sw.spearman(x, x**3) == pytest.approx(1.0)
    assert sw.spearman(x, -x) == pytest.approx(-1.0)
    r = stats.spearmanr(np.sin(x), np.cos(3 * x))
    assert sw.spearman(np.sin(x), np.cos(3 * x)) == pytest.approx(r.statistic)
    # p_beats' interval is Wilson's score interval: scipy's, at every count (0 and n included)
    n = 20
    for wins in (0, 1, 7, 19, 20):
        rms = np.ones((n, 2))
        rms[:wins, 0] = 0.5
        m = sw.RunMetrics(rms, rms, rms, rms, rms, np.zeros((n, 2), np.int64))
        res = sw.SweepResult(("a", "b"), ("inertia",), np.zeros((n, 1)), m, 0, {}, {})
        p, (lo, hi) = sw.p_beats(res, "a", "b")
        ref = stats.binomtest(wins, n).proportion_ci(0.95, method="wilson")
        assert p == wins / n
        np.testing.assert_allclose([lo, hi], [ref.low, ref.high], rtol=1e-9, atol=1e-15)


# ---------------------------------------------------------------- CLI


def test_cli_bad_input_exits_2(tmp_path, capsys):
    from fricjax.app.cli import main

    ctrl = tmp_path / "c.json"
    ctrl.write_text("{}")
    assert main(["sweep", str(ctrl), "--samples", "0", "--out", str(tmp_path / "o")]) == 2
    assert "--samples" in capsys.readouterr().err
    assert main(["sweep", str(tmp_path / "missing.json"), "--samples", "2"]) == 2
    assert "CONTROLLER.json" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


# ---------------------------------------------------------------- devices and hosts


def _run(code, env_extra=None, timeout=600):
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    env.update(env_extra or {})
    out = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        capture_output=True,
        text=True,
        env=env,
        timeout=timeout,
        cwd=ROOT,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    return out.stdout


@pytest.mark.slow
def test_sharded_over_four_devices_equals_one_device():
    out = _run(
        f"""
        import jax, numpy as np
        import fricjax
        from fricjax.controllers import pd, TABLE2_PD, dob, dob_gains
        import fricjax.sweep as sw
        assert len(jax.devices()) == 4, jax.devices()
        ctrls = {{"pd": (pd(), TABLE2_PD), "dob": (dob(), dob_gains(3.6, 0.21, 0.01, 0.02, 20.0,
                                                                  delay=1.0))}}
        kw = dict(seed=5, duration={DURATION}, chunk=6, progress=False)
        a = sw.run_sweep(ctrls, 10, devices=jax.devices()[:1], **kw)
        b = sw.run_sweep(ctrls, 10, **kw)
        assert b.timing["n_devices"] == 4 and a.timing["n_devices"] == 1
        for f in sw.RunMetrics._fields:
            assert np.array_equal(getattr(a.metrics, f), getattr(b.metrics, f)), f
        assert np.array_equal(a.params, b.params)
        print("IDENTICAL", a.metrics.rms[:2].tolist())
        """,
        {"XLA_FLAGS": "--xla_force_host_platform_device_count=4"},
    )
    assert "IDENTICAL" in out


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_two_processes_with_jax_distributed_equal_one(tmp_path):
    """The multi-host recipe: 2 local processes, coordinator on 127.0.0.1, gathered result equal
    to a single-process sweep."""
    port, out = _free_port(), tmp_path / "mh.npz"
    script = ROOT / "benchmarks" / "multihost_sweep.py"
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    procs = [
        subprocess.Popen(
            [
                sys.executable,
                str(script),
                "--coordinator",
                f"127.0.0.1:{port}",
                "--num-processes",
                "2",
                "--process-id",
                str(i),
                "--samples",
                "5",
                "--seed",
                "2",
                "--duration",
                str(DURATION),
                "--out",
                str(out),
            ],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for i in range(2)
    ]
    for p in procs:
        _, err = p.communicate(timeout=600)
        assert p.returncode == 0, err[-3000:]
    got = np.load(out)
    want = sw.run_sweep({"pd": (pd(), TABLE2_PD)}, 5, seed=2, duration=DURATION, progress=False)
    assert np.array_equal(got["params"], want.params)
    for f in sw.RunMetrics._fields:
        assert np.array_equal(got[f], getattr(want.metrics, f)), f
