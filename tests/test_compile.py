"""fricjax's XLA options (fricjax/_xla.py) and trace-time specializations, proved from the compiled
program (not from a timing): with them XLA compiles the closed-loop scan into one kernel, a
``call`` marked ``xla_cpu_small_call`` wrapping the whole while loop, and the top-level program
holds no while loop of its own (without them it does, and runs ~285 kernels per period)."""

import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from fricjax import _xla
from fricjax._util import safe_pow_abs
from fricjax.controllers import TABLE2_PD, pd
from fricjax.friction import StaticExponent, abs_pow, static_exponents, stribeck
from fricjax.plant import paper_joint
from fricjax.reference import paper_reference
from fricjax.simulate import _simulate, simulate

ROOT = Path(__file__).resolve().parents[1]

HOISTED = re.compile(
    r'call\(%[^)]*\), to_apply=%[\w.\-]+, frontend_attributes=\{xla_cpu_small_call="true"\}'
)
WHILE_OP = re.compile(r"\bwhile\(%")


def _entry(hlo: str) -> str:
    """The ENTRY computation of an HLO module's text."""
    start = hlo.index("\nENTRY ")
    return hlo[start : hlo.index("\n}", start)]


def _scan_is_one_kernel(hlo: str) -> bool:
    entry = _entry(hlo)
    return bool(HOISTED.search(entry)) and not WHILE_OP.search(entry)


def _args(duration=0.05):
    ref = jax.tree_util.tree_map(
        lambda x: jnp.asarray(x, float), paper_reference(duration=duration)
    )
    return ref, jax.random.PRNGKey(0), jnp.zeros_like(ref.t)


def test_flags_are_set_by_import():
    flags = os.environ.get("XLA_FLAGS", "")
    assert _xla.WHILE_LOOP_KEY in flags
    assert "--xla_force_host_platform_device_count=" in flags
    assert len(jax.local_devices()) == _xla.host_device_count()  # one CPU device per core


def test_closed_loop_scan_compiles_to_one_kernel():
    ref, key, dist = _args()
    joint = static_exponents(paper_joint())
    hlo = _simulate.lower(joint, pd(), TABLE2_PD, ref, key, dist, 1e-3, 10).compile().as_text()
    assert _scan_is_one_kernel(hlo), _entry(hlo)[:3000]


def test_jacfwd_and_batch_scans_compile_to_one_kernel():
    from fricjax.batch import batched

    ref, key, dist = _args()
    joint = paper_joint()

    def rms(kp):
        tr = _simulate(joint, pd(), TABLE2_PD._replace(kp=kp), ref, key, dist, 1e-3, 10)
        return jnp.sqrt(jnp.mean((tr.q - tr.q_ref) ** 2))

    for fn in (jax.jacfwd(rms),):
        hlo = jax.jit(fn).lower(jnp.asarray(TABLE2_PD.kp)).compile().as_text()
        assert _scan_is_one_kernel(hlo)
    n = len(jax.local_devices())
    kps = jnp.full((2 * n,), TABLE2_PD.kp)
    run = batched(rms)
    got = np.asarray(run(kps))
    assert got.shape == (2 * n,) and np.all(got == got[0])
    (prog,) = [p for p in run.__closure__ if isinstance(p.cell_contents, dict)]
    hlo = next(iter(prog.cell_contents.values())).lower(kps).compile().as_text()
    assert _scan_is_one_kernel(hlo)


def _python(code: str, env: dict) -> subprocess.CompletedProcess:
    env = {**{k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}, **env}
    return subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
        cwd=ROOT,
    )


PROBE = textwrap.dedent("""
    import jax, jax.numpy as jnp
    from fricjax.controllers import TABLE2_PD, pd
    from fricjax.plant import paper_joint
    from fricjax.reference import paper_reference
    from fricjax.simulate import _simulate
    import tests.test_compile as tc
    ref, key, dist = tc._args()
    hlo = _simulate.lower(paper_joint(), pd(), TABLE2_PD, ref, key, dist, 1e-3, 10)
    print("ONE_KERNEL", tc._scan_is_one_kernel(hlo.compile().as_text()), len(jax.devices()))
""")


def test_late_import_warns_once_naming_the_fix():
    # The backend started before fricjax: one warning naming the fix, the options not applied.
    code = textwrap.dedent("""
        import os, warnings, jax
        jax.devices()
        with warnings.catch_warnings(record=True) as w:
            warnings.simplefilter("always")
            import fricjax
            from fricjax import _xla
            _xla.configure()
        msgs = [str(x.message) for x in w if issubclass(x.category, _xla.XlaFlagsWarning)]
        print("WARNINGS", len(msgs), "FLAGS", os.environ.get("XLA_FLAGS"), len(jax.devices()))
        print(msgs[0])
        """)
    out = _python(code, {})
    assert out.returncode == 0, out.stderr[-2000:]
    assert "WARNINGS 1 FLAGS None 1" in out.stdout
    assert "import fricjax before" in out.stdout and "XLA_FLAGS=" in out.stdout


@pytest.mark.slow
def test_user_setting_wins_and_jax_first_import_still_works():
    # A conflicting user value of the threshold is kept (and so the loop is not hoisted);
    # the user's device count is kept.
    user = (
        "--xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold=1 "
        "--xla_force_host_platform_device_count=3"
    )
    code = "import os, fricjax; print('FLAGS', os.environ['XLA_FLAGS'])\n" + PROBE
    out = _python(code, {"XLA_FLAGS": user})
    assert out.returncode == 0, out.stderr[-2000:]
    assert f"FLAGS {user}\n" in out.stdout
    assert "ONE_KERNEL False 3" in out.stdout
    # No XLA_FLAGS at all: jax imported first (its backend not started) still gets the options.
    out = _python("import jax, fricjax\n" + PROBE, {})
    assert out.returncode == 0, out.stderr[-2000:]
    assert f"ONE_KERNEL True {_xla.host_device_count()}" in out.stdout
    # FRICJAX_XLA_FLAGS=0 turns the options off.
    out = _python("import fricjax\n" + PROBE, {"FRICJAX_XLA_FLAGS": "0"})
    assert out.returncode == 0, out.stderr[-2000:]
    assert "ONE_KERNEL False 1" in out.stdout


def test_merged_flags():
    opt = _xla.WHILE_LOOP_OPTION
    assert _xla.merged_flags("", 2) == (
        f"--xla_backend_extra_options={opt} --xla_force_host_platform_device_count=2"
    )
    assert _xla.merged_flags("--xla_backend_extra_options=a=1 --foo", None) == (
        f"--xla_backend_extra_options=a=1,{opt} --foo"
    )
    kept = "--xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold=5"
    assert _xla.merged_flags(kept + " --xla_force_host_platform_device_count=7", 2) == (
        kept + " --xla_force_host_platform_device_count=7"
    )
    with pytest.raises(ValueError, match="FRICJAX_HOST_DEVICES"):
        os.environ["FRICJAX_HOST_DEVICES"] = "zero"
        try:
            _xla.host_device_count()
        finally:
            del os.environ["FRICJAX_HOST_DEVICES"]


@pytest.mark.parametrize("k", [1, 2, 3, 4, 5])
def test_integer_exponent_matches_general_power(k):
    x = jnp.concatenate([jnp.linspace(-30.0, 30.0, 2001), jnp.array([0.0, 1e-300, -1e-12])])
    want = safe_pow_abs(x, jnp.asarray(float(k)))  # traced-style general form
    for p in (float(k), np.float64(k), StaticExponent(k), np.full(3, float(k))):
        got = abs_pow(x, p)
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=0)
    # derivatives agree too (finite at 0); 1e-300 left out: the general form's derivative
    # underflows there for k = 1 (0 instead of 1)
    x = x[:2002]
    g_spec = jax.vmap(jax.grad(lambda y: abs_pow(y, float(k))))(x)
    g_gen = jax.vmap(jax.grad(lambda y: safe_pow_abs(y, float(k) + 0 * y)))(x)
    assert np.all(np.isfinite(g_spec))
    np.testing.assert_allclose(g_spec, g_gen, rtol=1e-12, atol=1e-300)


def test_non_integer_or_traced_exponent_is_general():
    x = jnp.linspace(-2.0, 2.0, 11)
    np.testing.assert_array_equal(abs_pow(x, 1.5), safe_pow_abs(x, 1.5))
    f = jax.jit(lambda p: abs_pow(x, p))  # traced exponent
    np.testing.assert_allclose(f(2.0), x * x, rtol=1e-15)
    assert static_exponents(paper_joint().friction.stribeck._replace(delta=1.5)).delta == 1.5
    # gradient with respect to delta still flows (traced: the general form)
    st = paper_joint().friction.stribeck
    g = jax.grad(lambda d: stribeck(st._replace(delta=d), 0.003))(2.0)
    fd = (
        stribeck(st._replace(delta=2.0 + 1e-6), 0.003)
        - stribeck(st._replace(delta=2.0 - 1e-6), 0.003)
    ) / 2e-6
    np.testing.assert_allclose(g, fd, rtol=1e-6)


def test_specialized_simulation_matches_general():
    ref, key, dist = _args(duration=0.5)
    joint = paper_joint()
    spec = static_exponents(joint)
    assert isinstance(spec.friction.stribeck.delta, StaticExponent)
    a = _simulate(spec, pd(), TABLE2_PD, ref, key, dist, 1e-3, 10)  # x * x
    b = _simulate(joint, pd(), TABLE2_PD, ref, key, dist, 1e-3, 10)  # traced delta: pow
    for f in ("q", "qd", "tau_cmd", "friction"):
        np.testing.assert_allclose(getattr(a, f), getattr(b, f), rtol=1e-12, atol=1e-12)
    c = simulate(joint, pd(), TABLE2_PD, paper_reference(duration=0.5))
    np.testing.assert_array_equal(c.q, a.q)


def test_simulate_batch_equals_single_runs_on_every_device_count():
    """The runner pads a batch that does not divide over the devices and cuts it back; every run
    equals its own ``simulate`` and the result does not depend on the devices, to rounding
    (1e-12: a run in a vector lane and one in the scalar remainder loop round differently)."""
    from fricjax.batch import simulate_batch

    joint, ref = paper_joint(), paper_reference(duration=0.2)
    scales = np.array([0.9, 1.0, 1.15])
    stacked = joint._replace(inertia=joint.inertia * scales)
    keys = jax.random.split(jax.random.PRNGKey(4), 3)
    devs = jax.local_devices()
    a = simulate_batch(stacked, pd(), TABLE2_PD, ref, keys=keys, chunk_size=2)
    b = simulate_batch(stacked, pd(), TABLE2_PD, ref, keys=keys, devices=devs[:1])
    assert a.q.shape == (3, len(ref.t))
    np.testing.assert_allclose(a.q, b.q, rtol=0, atol=1e-12)
    for i, s in enumerate(scales):
        one = simulate(joint._replace(inertia=joint.inertia * s), pd(), TABLE2_PD, ref, key=keys[i])
        np.testing.assert_allclose(a.q[i], one.q, rtol=0, atol=1e-12)
        np.testing.assert_allclose(a.tau_cmd[i], one.tau_cmd, rtol=1e-12, atol=1e-12)
