"""The curated top-level API (fricjax/_api.py): every name resolves, the verbs are callable
modules, ``import fricjax`` stays light, and README's snippet runs."""

import re
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np

import fricjax as fj
from fricjax import _api

ROOT = Path(__file__).resolve().parents[1]


def test_every_name_of_the_api_resolves_to_what_its_module_defines():
    import importlib

    for name, (mod, attr) in _api.API.items():
        m = importlib.import_module(mod)
        assert getattr(fj, name) is (m if attr is None else getattr(m, attr)), name
    assert set(_api.API) <= set(dir(fj)) and sorted(fj.__all__) == sorted(_api.API)


def test_the_verbs_are_modules_and_calls():
    import fricjax.identify.pipeline as pipeline

    from fricjax.simulate import simulate

    assert fj.identify.pipeline is pipeline and callable(fj.identify)
    joint, ref = fj.paper_joint(), fj.paper_reference()
    a = fj.simulate(joint, fj.pd(), fj.TABLE2_PD, ref)
    b = simulate(joint, fj.pd(), fj.TABLE2_PD, ref)
    np.testing.assert_array_equal(np.asarray(a.q), np.asarray(b.q))
    try:
        fj.no_such_name  # noqa: B018
    except AttributeError as e:
        assert "no_such_name" in str(e)
    else:
        raise AssertionError("an unknown name must raise AttributeError")


def test_import_fricjax_loads_neither_cvxpy_nor_the_library():
    code = textwrap.dedent(
        """
        import sys
        import fricjax
        heavy = [m for m in ("cvxpy", "matplotlib", "fricjax.simulate", "fricjax.identify")
                 if m in sys.modules]
        print(heavy)
        """
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout + out.stderr


def test_readme_snippet_runs_and_prints_what_it_says():
    s = (ROOT / "README.md").read_text()
    code = re.search(r"```python\n(.*?)```", s, re.S).group(1)
    ns = {}
    exec(compile(code, "README.md", "exec"), ns)
    documented = float(re.search(r"# ([0-9.]+) rad", code).group(1))
    assert abs(float(fj.rms_error(ns["traj"])) - documented) < 5e-5
