"""fricjax.formats: every file kind round-trips write -> read, a defect is one line naming the
field, the value and the fix, and the numpy-only reader (fricjax.plainjson, in the package and
loaded alone by path) accepts and rejects exactly the files the JAX-side readers do."""

import copy
import json
import subprocess
import sys
import textwrap
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
from examples import params_dict

from fricjax import formats, plainjson
from fricjax.errors import CheckpointError, DataError, FricjaxError

ROOT = Path(__file__).resolve().parents[1]
PLAINJSON = ROOT / "fricjax" / "plainjson.py"
PD = {"kind": "pd", "kp": 3.6, "kd": 0.21}


def _certificate():
    """A one-state, one-vertex certificate: xdot = -x + w + u, z = x, u = K x."""
    return {
        "K": [[-1.0]],
        "P": [[1.0]],
        "gamma": 2.0,
        "max_pole": None,
        "gain_bound": None,
        "status": "optimal",
        "vertices": [{"A": [[-1.0]], "B1": [[1.0]], "B2": [[1.0]], "C1": [[1.0]]}],
        "controller": dict(PD),
    }


#: One valid file per kind (what its writer writes, smallest form).
EXAMPLES = {
    "params": params_dict(),
    "controller": _certificate(),
    "tuned": {"controller": dict(PD), "rms_initial": 2.0, "rms_final": 1.0, "history": []},
    "tuned_gains": {"about": "test", "gains": {"pd": dict(PD)}},
    "tuned_v2": {
        "settings": {},
        "chatter_bound": 0.01,
        "controllers": {"pd": {"order": None, "nominal": dict(PD), "robust": dict(PD)}},
    },
    "controllers": {"controllers": {"pd": dict(PD)}},
    "sweep_summary": {
        "controllers": {"pd": {"rms_median": "inf"}},
        "n_samples": 2,
        "chatter_bound": 0.01,
    },
    "checkpoint": {
        "problem": "ab" * 32,
        "iteration": 1,
        "x": [[0.0, 0.1]],
        "cost": ["inf"],
        "grad": [[0.0, 0.0]],
        "hess": [[[1.0, 0.0], [0.0, 1.0]]],
        "rms": [0.001],
        "radius": [0.5],
        "done": [False],
        "history": [{"iteration": 0}],
        "runs": 4,
        "model_runs": 2,
        "cert": 1,
        "seconds": 1.5,
    },
    "drive": {"kind": "prismatic", "effort_limit": "inf", "dt": 0.001, "compliant": False},
    "demo_results": {"rms": {"pd": 0.0126}, "chatter": {}, "ratios": {}},
    "design": {
        "joint": "params.json",
        "rules": {"chatter_bound": 2.9, "box": {"inertia": 0.2}, "reference": "the log's q_ref"},
        "settings": {"budget": 360.0},
        "kinds": {"pd": {"status": "pending"}},
        "stages": [],
    },
    "gains": dict(PD),
}


def test_every_kind_has_an_example_and_a_tag_of_its_own():
    assert set(EXAMPLES) == set(formats.SCHEMAS)
    tags = [formats.tag(k) for k in formats.SCHEMAS if formats.tag(k)]
    assert len(set(tags)) == len(tags) == len(formats.SCHEMAS) - 1  # gains: untagged


@pytest.mark.parametrize("kind", sorted(EXAMPLES))
def test_round_trip(kind, tmp_path):
    obj = copy.deepcopy(EXAMPLES[kind])
    path = formats.write(kind, tmp_path / "sub" / f"{kind}.json", obj)
    assert obj == EXAMPLES[kind]  # the caller's dict is not changed
    back = formats.read(kind, path)
    t = formats.tag(kind)
    assert back == ({"format": t, **obj} if t else obj)
    assert formats.read(kind, back) is back  # a parsed dict: the same checks, no copy
    if t:
        assert next(iter(json.loads(path.read_text()))) == "format"  # the tag first
        assert formats.kind_of(back) == kind
        with pytest.raises(DataError, match=rf"^{kind}\.format: expected '{t}'"):
            formats.write(kind, tmp_path / "x.json", {**obj, "format": "fricjax.other/1"})
        assert not (tmp_path / "x.json").exists()


@pytest.mark.parametrize(
    "kind, name",
    [
        ("params", "gradient_tuned.json"),
        ("tuned", "gradient_tuned.json"),
        ("tuned_gains", "tuned_gains.json"),
        ("tuned_v2", "tuned_v2.json"),
        ("controller", "synthesized.json"),
    ],
)
def test_shipped_files_read(kind, name):
    path = resources.files("fricjax") / "data" / name
    if kind == "params":  # a tuned file is not a params file
        with pytest.raises(DataError, match=r"params\.format: expected 'fricjax.params/1'"):
            formats.read(kind, path)
        return
    d = formats.read(kind, path)
    assert formats.kind_of(d) == kind


def _drop(*keys):
    def edit(d):
        *head, last = keys
        for k in head:
            d = d[k]
        del d[last]

    return edit


def _set(value, *keys):
    def edit(d):
        *head, last = keys
        for k in head:
            d = d[k]
        d[last] = value

    return edit


#: (kind, edit, what the one-line message must hold: field, value).
DEFECTS = [
    ("design", _set("done", "kinds", "pd", "status"), r"^design\.kinds\.pd\.status: .*done"),
    ("params", _drop("inertia"), r"^params\.inertia: expected a value, got nothing"),
    ("params", _drop("fuzzy", "alpha"), r"^params\.fuzzy\.alpha: expected a value"),
    (
        "params",
        _set("fricjax.controller/1", "format"),
        r"^params\.format: .*'fricjax.controller/1'",
    ),
    ("params", _set("abc", "inertia"), r"^params\.inertia: expected a number, got 'abc'"),
    ("params", _set(True, "sigma0"), r"^params\.sigma0: expected a number, got True"),
    ("params", _set([0.1, "x", 0.2], "fuzzy", "nodes"), r"^params\.fuzzy\.nodes\[1\]: .*'x'"),
    ("params", _set([0.0, 1.0], "fuzzy", "alpha"), r"^params\.fuzzy: expected nodes and alpha"),
    ("controller", _set([], "vertices"), r"^controller\.vertices: expected a non-empty list"),
    ("controller", _drop("vertices", 0, "C1"), r"^controller\.vertices\[0\]\.C1: expected a value"),
    ("controller", _set("x", "gamma"), r"^controller\.gamma: expected a number, got 'x'"),
    ("controller", _drop("controller", "kd"), r"^controller\.controller\.kd: expected a value"),
    ("controller", _set("lqr", "controller", "kind"), r"^controller\.controller\.kind: .*'lqr'"),
    ("controller", _set([[1.0], [1.0, 2.0]], "K"), r"^controller\.K: expected a list of"),
    ("tuned", _set("fricjax.tuned/2", "format"), r"^tuned\.format: expected 'fricjax.tuned/1'"),
    ("tuned", _drop("controller"), r"^tuned\.controller: expected a value"),
    ("tuned", _set("1.0", "rms_final"), r"^tuned\.rms_final: expected a number, got '1.0'"),
    ("tuned_gains", _set(3.6, "gains", "pd"), r"^tuned gains\.gains\.pd: expected a JSON object"),
    ("tuned_v2", _drop("controllers", "pd", "robust"), r"^tuned v2 gains\.controllers\.pd\.robust"),
    ("controllers", _drop("controllers", "pd", "kind"), r"^controllers\.controllers\.pd\.kind"),
    ("sweep_summary", _set(2.5, "n_samples"), r"^summary\.n_samples: expected an integer, got 2.5"),
    ("checkpoint", _drop("iteration"), r"^checkpoint\.iteration: expected a value"),
    ("checkpoint", _set([[0.0], [1.0, 2.0]], "x"), r"^checkpoint\.x: expected a list of equal"),
    (
        "drive",
        _set("linear", "kind"),
        r"^drive\.kind: expected revolute or prismatic, got 'linear'",
    ),
    ("drive", _set(1.0, "torque_limt"), r"^drive: expected fields among .*'torque_limt'"),
    ("drive", _set("fast", "dt"), r"^drive\.dt: expected a number, got 'fast'"),
    ("demo_results", _set({"pd": "x"}, "rms"), r"^results\.rms\.pd: expected a number"),
    ("gains", _drop("kp"), r"^gains\.kp: expected a value, got nothing \(missing key\); "),
]


@pytest.mark.parametrize(
    "kind, edit, pattern", DEFECTS, ids=[f"{k}-{p[1:30]}" for k, _, p in DEFECTS]
)
def test_a_defect_is_one_line_naming_the_field(kind, edit, pattern, tmp_path):
    d = (
        {"format": formats.tag(kind), **copy.deepcopy(EXAMPLES[kind])}
        if formats.tag(kind)
        else (copy.deepcopy(EXAMPLES[kind]))
    )
    edit(d)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(d))
    error = CheckpointError if kind == "checkpoint" else DataError
    for src in (path, d):
        with pytest.raises(error, match=pattern) as e:
            formats.read(kind, src)
        text = str(e.value)
        assert "\n" not in text and "; " in text  # one line, ending with the fix


def test_json_text_defects(tmp_path):
    cases = {
        "nan.json": ('{"inertia": NaN}', r"^PARAMS\.inertia: expected a finite number"),
        "big.json": ('{"a": [1, 1e300]}', r"^PARAMS\.a\[1\]: expected a finite number"),
        "bad.json": ("{not json", r"^PARAMS: expected valid JSON"),
        "list.json": ("[1, 2]", r"^PARAMS: expected a JSON object, got 'list'"),
    }
    for name, (text, pattern) in cases.items():
        (tmp_path / name).write_text(text)
        with pytest.raises(DataError, match=pattern):
            formats.read("params", tmp_path / name, what="PARAMS")
    (tmp_path / "bin.json").write_bytes(b"\xff\xfe\x00garbage")
    for path, pattern in (
        (tmp_path / "bin.json", "a UTF-8 JSON text file"),
        (tmp_path / "none.json", "expected an existing file"),
        (tmp_path, "expected a file"),
        (3, "expected a path or a dict"),
    ):
        with pytest.raises(DataError, match=pattern):
            formats.read("params", path)
    with pytest.raises(CheckpointError, match="^checkpoint: expected valid JSON"):
        formats.read("checkpoint", tmp_path / "bad.json")


def test_read_arrays_and_partial_checks():
    p = formats.read("params", params_dict(), arrays=True)
    assert p["fuzzy"]["nodes"].dtype == float and p["fuzzy"]["nodes"].shape == (3,)
    assert np.isnan(p["fuzzy"]["levels"][1]) and p["inertia"] == 0.01
    assert isinstance(p["steady_state"]["friction"], np.ndarray)
    s = formats.read("sweep_summary", EXAMPLES["sweep_summary"], arrays=True)
    assert s["controllers"] == {"pd": {"rms_median": "inf"}}  # values of "obj": as they are
    # only: just the named fields (no tag), each required
    assert formats.read(
        "params", {"inertia": 1.0, "fuzzy": params_dict()["fuzzy"]}, only=("inertia",)
    )
    with pytest.raises(DataError, match=r"^PARAMS\.fuzzy: expected a value"):
        formats.read("params", {"inertia": 1.0}, what="PARAMS", only=("inertia", "fuzzy"))
    # need: fields this reader needs beyond the schema's
    with pytest.raises(DataError, match=r"^controller\.K: expected a value"):
        formats.read("controller", {"controller": PD}, need=formats.CERTIFICATE)
    # several kinds: told apart by tag or shape
    assert formats.read(("controller", "tuned"), {"format": "fricjax.tuned/1", **EXAMPLES["tuned"]})
    with pytest.raises(DataError, match=r"^f: expected a controller or tuned file, got \['x'\]"):
        formats.read(("controller", "tuned"), {"x": 1}, what="f")


def test_require_and_check_raise_the_class_asked():
    from fricjax.errors import ParameterError

    with pytest.raises(ParameterError, match=r'^gains\.kd: .*missing key\); add "kd" to gains$'):
        formats.require({"kp": 1.0}, ("kp", "kd"), "gains", error=ParameterError)
    with pytest.raises(DataError, match=r"^x: expected a JSON object, got 'list'"):
        formats.require([], ("a",), "x")
    formats.check("gains:dob", {"kp": 1, "kd": 0.1, "inertia": 0.01, "fv": 0.0, "cutoff": 20}, "d")
    with pytest.raises(DataError, match=r"^d\.cutoff: expected a value"):
        formats.check("gains:dob", {"kp": 1, "kd": 0.1, "inertia": 0.01, "fv": 0.0}, "d")
    assert issubclass(DataError, ValueError) and issubclass(DataError, FricjaxError)


# ------------------------------------------------------------------ the readers agree


def _params_variants() -> dict:
    """Params files the readers must agree on: name -> (JSON text, accepted)."""
    good = params_dict()
    v = {"good (a null level)": (good, True)}
    v["no tag"] = ({k: x for k, x in good.items() if k != "format"}, False)
    v["tag of a controller"] = ({**good, "format": "fricjax.controller/1"}, False)
    for k in ("inertia", "bias", "stribeck", "sigma0", "fuzzy"):
        v[f"no {k}"] = ({x: y for x, y in good.items() if x != k}, False)
    for path, value in (
        (("inertia",), "abc"),
        (("inertia",), [1, 2]),
        (("bias",), None),
        (("sigma0",), True),
        (("stribeck", "fv"), "x"),
        (("fuzzy", "nodes"), [0.1, "x", 0.2]),
        (("fuzzy", "nodes"), "0.1, 0.2"),
        (("fuzzy", "alpha"), [0.0, 1.0]),
        (("fuzzy", "d0"), {}),
        (("uncertainty", "dd0"), "small"),
    ):
        d = copy.deepcopy(good)
        _set(value, *path)(d)
        v[f"{'.'.join(path)} = {value!r}"] = (d, False)
    for path in (("fuzzy", "alpha"), ("fuzzy", "d0"), ("stribeck", "vs")):
        d = copy.deepcopy(good)
        _drop(*path)(d)
        v[f"no {'.'.join(path)}"] = (d, False)
    out = {name: (json.dumps(d), ok) for name, (d, ok) in v.items()}
    out["NaN literal"] = (json.dumps(good).replace('"inertia": 0.01', '"inertia": NaN'), False)
    out["absurd number"] = (json.dumps(good).replace('"bias": 0.001', '"bias": 1e300'), False)
    out["not JSON"] = (json.dumps(good)[:-2], False)
    return out


def _accepts(read, path) -> bool:
    try:
        read(path)
    except (ValueError, TypeError) as err:
        assert isinstance(err, FricjaxError), f"{path.name}: {err!r}"  # never a bare error
        assert "\n" not in str(err)
        return False
    return True


def _run_alone(reader: str, paths) -> list[bool]:
    """What ``plainjson.<reader>`` loaded by path (no fricjax package, no JAX) accepts."""
    code = f"""
        import importlib.util, json, sys
        sys.modules["jax"] = None
        spec = importlib.util.spec_from_file_location("pj", {str(PLAINJSON)!r})
        pj = importlib.util.module_from_spec(spec); spec.loader.exec_module(pj)
        out = []
        for p in {[str(p) for p in paths]!r}:
            try:
                pj.{reader}(p)
                out.append(True)
            except pj.DataError:
                out.append(False)
        assert not any(m == "fricjax" or m.startswith("fricjax.") for m in sys.modules)
        print(json.dumps(out))
    """
    out = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


def test_plainjson_and_the_jax_readers_agree_on_params_files(tmp_path):
    from fricjax.identify import load_params

    from fricjax.design.synthesize import load_params_file

    variants = _params_variants()
    paths = []
    for i, (name, (text, ok)) in enumerate(variants.items()):
        p = tmp_path / f"{i}.json"
        p.write_text(text)
        paths.append(p)
        got = {
            "plainjson": _accepts(plainjson.load_params, p),
            "identify.load_params": _accepts(load_params, p),
            "synthesize.load_params_file": _accepts(load_params_file, p),
        }
        assert set(got.values()) == {ok}, (name, got)
    alone = _run_alone("load_params", paths)
    assert alone == [ok for _, ok in variants.values()]


def test_plainjson_and_the_jax_readers_agree_on_controller_files(tmp_path):
    from fricjax.design.lmi import verify_json

    good = _certificate()
    variants = {"good": (good, True)}
    for name, edit in (
        ("no K", _drop("K")),
        ("no vertices", _drop("vertices")),
        ("empty vertices", _set([], "vertices")),
        ("vertex without C1", _drop("vertices", 0, "C1")),
        ("K = 'abc'", _set("abc", "K")),
        ("gamma = 'x'", _set("x", "gamma")),
        ("ragged A", _set([[1.0], [1.0, 2.0]], "vertices", 0, "A")),
        ("gains without kd", _drop("controller", "kd")),
        ("tag of params", _set("fricjax.params/1", "format")),
    ):
        d = copy.deepcopy(good)
        edit(d)
        variants[name] = (d, False)
    variants["failed synthesis"] = ({**good, "controller": None, "K": [[None]]}, True)
    paths = []
    for i, (name, (d, ok)) in enumerate(variants.items()):
        p = tmp_path / f"{i}.json"
        p.write_text(json.dumps(d))
        paths.append(p)
        got = {
            "plainjson": _accepts(plainjson.load_controller, p),
            "lmi.verify_json": _accepts(lambda q: verify_json(json.loads(q.read_text())), p),
        }
        assert set(got.values()) == {ok}, (name, got)
    assert _run_alone("load_controller", paths) == [ok for _, ok in variants.values()]


# ------------------------------------------------------------------ the one CSV reader


def test_reference_and_log_share_the_csv_reader(tmp_path):
    from fricjax.identify.log import load_log

    from fricjax.app.identify_cli import _add_drive_and_reference
    from fricjax.drivespec import read_reference_csv

    t = np.arange(600) * 1e-3
    q_ref = 0.1 * np.sin(2 * np.pi * t)
    lines = ["t;q;tau;q_ref"] + [
        ";".join(repr(float(x)) for x in (a, 0.99 * b, np.cos(a), b)) for a, b in zip(t, q_ref)
    ]
    path = tmp_path / "log.csv"
    path.write_text("\n".join(lines) + "\n")  # ';'-separated: both read it alike
    r = read_reference_csv(path, 1e-3)
    np.testing.assert_allclose(r.q[50:-50], q_ref[50 : len(r.q) - 50], atol=1e-3)  # smoothed
    params = {}
    _add_drive_and_reference(params, load_log(path), path)
    np.testing.assert_allclose(params["reference"]["q"], q_ref, atol=1e-12)
    path.write_text("t,q_ref\n0.0,0.1\n0.001,high\n")
    with pytest.raises(DataError, match=r"--reference: q_ref: expected numbers, got 'high'"):
        read_reference_csv(path, 1e-3)
    path.write_text("0.0,0.1\n0.001,0.2\n")
    with pytest.raises(DataError, match="row 1 is numbers, not a header"):
        read_reference_csv(path, 1e-3)
