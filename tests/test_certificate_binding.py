"""A controller file's certificate is bound to its gains (issue 29, item 2) and carries one common
Lyapunov matrix where one exists (issue 25): checked with numpy alone, refused by every command
that runs the file unless --no-certificate-check."""

import copy
import json

import numpy as np
import pytest

from fricjax.controllers import TABLE2_PD
from fricjax.design.lmi_sampled import synthesize_search
from fricjax.design.synthesize import sampled_to_json
from fricjax.plainjson import certificate_digest, verify_sampled
from fricjax.plant import paper_joint

NODES = (-0.5, -0.1, 0.1, 0.5)
BOX = {"inertia": 0.1, "sigma0": 0.1}


@pytest.fixture(scope="module")
def bound():
    """A PD synthesized on four sliding nodes x a small box, written as controller.json."""
    j = paper_joint()
    r = synthesize_search("pd", TABLE2_PD, j, BOX, nodes=NODES, points=9, refine=0)
    assert r.status == "optimal", r.binding
    d = sampled_to_json(r, r.gains, {}, kind="pd", joint_name="paper_joint", box=BOX, joint=j)
    return {"format": "fricjax.controller/1", **d}


def test_common_p_is_written_and_holds_by_eigvalsh(bound):
    s = bound["sampled"]
    assert s["certificate"] == "common" and s["P"]["common_status"] == "feasible"
    P = np.asarray(s["P"]["common"])
    eps = s["P"]["margin"]
    A = np.stack([np.asarray(v["A_cl"]) for v in s["vertices"]])
    # independent: eigvalsh of P and of (1 - eps) P - A' P A at every stored vertex
    assert np.linalg.eigvalsh(P)[0] > 0
    L = (1 - eps) * P - np.swapaxes(A, 1, 2) @ P @ A
    assert np.all(np.linalg.eigvalsh(0.5 * (L + np.swapaxes(L, 1, 2)))[:, 0] > 0)
    rep = verify_sampled(bound)
    assert rep["ok"], rep["reasons"]
    assert rep["certificate"] == "common" and np.all(rep["common_min_eig"] > 0)
    assert s["digest"] == certificate_digest(bound)


def _edits():
    def scale_gain(d):
        d["controller"]["kp"] *= 10

    def negate(d):
        d["controller"]["kp"] *= -1
        d["controller"]["kd"] *= -1

    def change_K(d):
        d["sampled"]["K"][0][0] *= 1.01

    def delete_vertices(d):
        d["sampled"]["vertices"] = d["sampled"]["vertices"][:1]
        d["sampled"]["P"]["per_vertex"] = d["sampled"]["P"]["per_vertex"][:1]

    def infeasible_status(d):
        d["status"] = "infeasible"
        d["sampled"]["status"] = "infeasible"

    def acl_x1000(d):
        v = d["sampled"]["vertices"][0]
        v["A_cl"] = (1000 * np.asarray(v["A_cl"])).tolist()

    def p_negated(d):
        d["sampled"]["P"]["common"] = (-np.asarray(d["sampled"]["P"]["common"])).tolist()

    def no_digest(d):
        del d["sampled"]["digest"]

    return [
        scale_gain,
        negate,
        change_K,
        delete_vertices,
        infeasible_status,
        acl_x1000,
        p_negated,
        no_digest,
    ]


@pytest.mark.parametrize("edit", _edits(), ids=lambda f: f.__name__)
def test_tampered_file_is_refused_by_the_verifier(bound, edit):
    d = copy.deepcopy(bound)
    edit(d)
    rep = verify_sampled(d)
    assert not rep["ok"] and rep["reasons"]


def test_p_negated_is_refused_even_with_a_recomputed_digest(bound):
    """The digest binds; the numbers are still checked on their own."""
    d = copy.deepcopy(bound)
    d["sampled"]["P"]["common"] = (-np.asarray(d["sampled"]["P"]["common"])).tolist()
    d["sampled"]["digest"] = certificate_digest(d)
    rep = verify_sampled(d)
    assert not rep["ok"] and any("P.common" in r for r in rep["reasons"])
    d = copy.deepcopy(bound)  # K changed with the gains and the digest: A_cl no longer matches
    d["controller"]["kp"] *= 10
    d["sampled"]["digest"] = certificate_digest(d)
    assert any("sampled.K" in r for r in verify_sampled(d)["reasons"])


@pytest.mark.parametrize("cmd", ["replay", "export-c", "sweep", "tune"])
def test_every_command_refuses_a_tampered_file(bound, cmd, tmp_path, capsys, monkeypatch):
    from fricjax.app.cli import main

    good = tmp_path / "good.json"
    good.write_text(json.dumps(bound))
    d = copy.deepcopy(bound)
    d["controller"]["kp"] *= 10
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(d))
    argv = {
        "replay": ["replay", str(bad)],
        "export-c": ["export-c", str(bad), "--out", str(tmp_path / "c")],
        "sweep": [
            "sweep",
            str(bad),
            "--samples",
            "1",
            "--duration",
            "0.1",
            "--out",
            str(tmp_path / "s"),
            "--no-progress",
        ],
        "tune": [
            "tune",
            "--method",
            "trust-region",
            "--start",
            str(bad),
            "--steps",
            "1",
            "--out",
            str(tmp_path / "t.json"),
            "--no-progress",
        ],
    }[cmd]
    import io

    monkeypatch.setattr("sys.stdin", io.StringIO(""))
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "certificate" in err[0] and "--no-certificate-check" in err[0]
    assert not (tmp_path / "c").exists()
    if cmd in ("replay", "export-c"):  # the good file passes; the flag runs the bad one, saying so
        argv_good = [str(good) if a == str(bad) else a for a in argv]
        assert main(argv_good) == 0
        capsys.readouterr()
        assert main(argv + ["--no-certificate-check"]) == 0
        assert "NOT checked" in capsys.readouterr().err


def test_synthesis_under_the_common_p_constraint():
    """With ``common``, the chosen K carries one P (checked by eigvalsh); on a node set whose
    frozen models share none (v = 0 with the sliding nodes, measured), it is infeasible and
    says why."""
    j = paper_joint()
    r = synthesize_search("pd", TABLE2_PD, j, BOX, nodes=NODES, points=9, refine=0, common=True)
    assert r.status == "optimal", r.binding
    d = sampled_to_json(r, r.gains, {}, kind="pd", joint_name="paper_joint", box=BOX)
    P = np.asarray(d["sampled"]["P"]["common"])
    A = np.stack([np.asarray(v["A_cl"]) for v in d["sampled"]["vertices"]])
    L = (1 - d["sampled"]["P"]["margin"]) * P - np.swapaxes(A, 1, 2) @ P @ A
    assert np.all(np.linalg.eigvalsh(0.5 * (L + np.swapaxes(L, 1, 2)))[:, 0] > 0)
    r0 = synthesize_search(
        "pd", TABLE2_PD, j, {}, nodes=(0.0, 0.1), points=9, refine=0, common=True
    )
    assert r0.status == "infeasible" and "common Lyapunov matrix" in r0.binding


@pytest.mark.parametrize("where", ["A_cl", "per_vertex", "common"])
@pytest.mark.parametrize("bad", [None, "inf", [[1.0, 2.0], [3.0]], [[float("inf")]]])
def test_malformed_matrices_are_reasons_not_exceptions(bound, where, bad):
    """null, a string, a ragged or a non-finite matrix anywhere in the certificate: the verifier
    says which matrix is unusable (issue 29 item 10) instead of raising LinAlgError/ValueError."""
    d = copy.deepcopy(bound)
    s = d["sampled"]
    if where == "A_cl":
        s["vertices"][3]["A_cl"] = bad
    elif where == "per_vertex":
        s["P"]["per_vertex"][3] = bad
    else:
        s["P"]["common"] = bad
    rep = verify_sampled(d)
    assert not rep["ok"]
    assert any(where.replace("per_vertex", "P") in r or "A_cl" in r for r in rep["reasons"]), rep
