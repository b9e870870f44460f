"""The persistent compilation cache that ``import fricjax`` turns on (fricjax/_cache.py)."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from fricjax._cache import cache_dir


def test_cache_dir_follows_the_platform_and_the_environment(tmp_path):
    home = Path.home()
    assert cache_dir({}, "linux") == home / ".cache" / "fricjax" / "jax"
    assert cache_dir({"XDG_CACHE_HOME": str(tmp_path)}, "linux") == tmp_path / "fricjax" / "jax"
    assert cache_dir({}, "darwin") == home / "Library" / "Caches" / "fricjax" / "jax"
    assert cache_dir({"LOCALAPPDATA": str(tmp_path)}, "win32") == tmp_path / "fricjax" / "jax"
    assert cache_dir({"FRICJAX_CACHE": str(tmp_path / "c")}, "linux") == tmp_path / "c"
    assert cache_dir({"FRICJAX_CACHE": "1"}, "linux") == home / ".cache" / "fricjax" / "jax"
    for off in ("0", "off", "False", "no"):
        assert cache_dir({"FRICJAX_CACHE": off}, "linux") is None


# A computation that compiles for well over MIN_COMPILE_S (a scan of the built-in joint), run in
# a fresh process; it prints how many compilations the persistent cache answered.
_PROGRAM = """
import jax
import fricjax
from jax._src import monitoring
hits = []
monitoring.register_event_listener(
    lambda name, **kw: hits.append(name) if name == '/jax/compilation_cache/cache_hits' else None)
from fricjax.controllers import TABLE2_PD, pd
from fricjax.plant import paper_joint
from fricjax.reference import paper_reference
from fricjax.simulate import rms_error, simulate
print(float(rms_error(simulate(paper_joint(), pd(), TABLE2_PD, paper_reference(duration=0.3)))))
print(jax.config.jax_compilation_cache_dir)
print(len(hits))
"""


def _run(env):
    out = subprocess.run(
        [sys.executable, "-c", _PROGRAM], env=env, capture_output=True, text=True, timeout=600
    )
    assert out.returncode == 0, out.stderr
    rms, folder, hits = out.stdout.split()[-3:]
    return float(rms), folder, int(hits)


@pytest.mark.slow
def test_a_second_process_reads_what_the_first_compiled(tmp_path):
    env = {**os.environ, "FRICJAX_CACHE": str(tmp_path / "cache")}
    env.pop("JAX_COMPILATION_CACHE_DIR", None)
    rms1, folder, hits1 = _run(env)
    assert folder == str(tmp_path / "cache") and hits1 == 0
    assert any((tmp_path / "cache").iterdir())
    rms2, _, hits2 = _run(env)
    assert hits2 >= 1
    assert rms2 == rms1  # the cached executable computes the same trajectory, bit for bit
    env["FRICJAX_CACHE"] = "0"
    _, folder_off, hits_off = _run(env)
    assert folder_off == "None" and hits_off == 0


def test_the_users_own_cache_folder_wins(tmp_path):
    program = "import fricjax, jax; print(jax.config.jax_compilation_cache_dir)"
    env = {**os.environ, "JAX_COMPILATION_CACHE_DIR": str(tmp_path / "mine")}
    out = subprocess.run(
        [sys.executable, "-c", program], env=env, capture_output=True, text=True, timeout=120
    )
    assert out.stdout.strip() == str(tmp_path / "mine"), out.stderr
