"""The tuner's common-P certificate (tune.certificate.CommonCertificate): the fast check against
the kept P, the SDP solve when it fails, what the history and tuned.json record, and the
loader's check of a tuned file (checked with eigvalsh, not the module's own helpers)."""

import copy
from pathlib import Path

import numpy as np
import pytest
from fricjax.tune.certificate import CommonCertificate
from fricjax.tune.tuner import TuneSettings, build_problem, run_problem, tuned_to_json

from fricjax.controllers import TABLE2_PD
from fricjax.design.lmi_sampled import certify_sampled, synthesize_search
from fricjax.design.sampled_certificate import require_certificate
from fricjax.errors import DataError
from fricjax.plant import paper_joint, total_inertia
from fricjax.reference import paper_reference

NODES = (-0.5, -0.1, 0.1, 0.5)  # sliding nodes: a common P exists there (v = 0 breaks it)
BOX = {"inertia": 0.1, "sigma0": 0.1}
UNSEEN_LIGHT = Path(__file__).parent / "data" / "unseen" / "light_params.json"


@pytest.fixture(scope="module")
def start():
    j = paper_joint()
    g0 = TABLE2_PD._replace(ff_inertia=float(total_inertia(j)))
    r = synthesize_search("pd", g0, j, BOX, nodes=NODES, points=9, refine=0)
    assert r.status == "optimal"
    return j, r.gains


def _eigvalsh_ok(P, A, eps):
    L = (1 - eps) * P - np.swapaxes(A, -1, -2) @ P @ A
    return np.linalg.eigvalsh(P)[0] > 0 and np.all(
        np.linalg.eigvalsh(0.5 * (L + np.swapaxes(L, -1, -2)))[:, 0] > 0
    )


def test_fast_check_then_solve(start):
    j, g = start
    cert = CommonCertificate(g, j, BOX, nodes=NODES)
    assert cert.P is not None and cert.n_solves == 1
    near = g._replace(kp=1.02 * g.kp)
    wild = g._replace(kp=1e4 * g.kp)  # unstable somewhere: never reaches the LMI
    st = cert([g, near, wild])
    assert [s.status for s in st] == ["common P (fast check)"] * 2 + ["unstable vertex"]
    assert st[0].feasible and st[1].feasible and not st[2].feasible
    assert cert.n_fast == 2 and cert.n_solves == 1
    A = cert.closed_loops(near)
    assert _eigvalsh_ok(cert.P, A, cert.margin)
    # the same vertices as the frozen check (spectral radii agree, coordinates aside)
    rho = certify_sampled("pd", near, j, BOX, exclude=cert.excluded).rho
    np.testing.assert_allclose(np.sort(np.max(np.abs(np.linalg.eigvals(A)), -1)), np.sort(rho))
    cert.P = np.diag(np.arange(1.0, A.shape[1] + 1))  # a P that fails: the SDP is solved again
    st = cert([near])[0]
    assert st.status == "common P (SDP solve)" and cert.n_solves == 2
    assert _eigvalsh_ok(cert.P, A, cert.margin)


class _Factory:
    def for_joint(self, joint, template):
        return CommonCertificate(template, joint, BOX, nodes=NODES)


@pytest.mark.slow
def test_tuned_under_common_p_records_it_and_is_checked_on_load(start):
    j, g = start
    prob = build_problem(
        j,
        start=g,
        reference=paper_reference(duration=1.0),
        plants=1,
        seeds=1,
        certificate=_Factory(),
        settings=TuneSettings(steps=2),
    )
    res = run_problem(prob)
    assert res.history and all(h["lmi_status"].startswith("common P") for h in res.history)
    d = tuned_to_json(res, prob)
    c = d["certificate"]
    assert c["status"] == "feasible" and c["checks"]["fast_checks"] >= 1
    require_certificate(d, "tuned.json")  # rebuilt from the gains on the built-in joint
    bad = copy.deepcopy(d)
    bad["controller"]["kp"] *= 10
    with pytest.raises(DataError, match="digest"):
        require_certificate(bad, "tuned.json")
    bad = copy.deepcopy(d)
    bad["certificate"]["P"]["common"] = (-np.asarray(c["P"]["common"])).tolist()
    with pytest.raises(DataError):
        require_certificate(bad, "tuned.json")
    # with a "plant" block the vertices are rebuilt on that joint (here another one, with the
    # digest recomputed as an editor could): the built-in joint's P does not hold there
    from fricjax.app.user_joint import plant_block
    from fricjax.drivespec import drive_from_json
    from fricjax.params import load_params
    from fricjax.plainjson import tuned_digest

    params = load_params(str(UNSEEN_LIGHT))
    moved = copy.deepcopy(d)
    moved["plant"] = plant_block(params, drive_from_json(params["drive"]))
    moved["certificate"]["digest"] = tuned_digest(moved)
    with pytest.raises(DataError, match="not positive definite|states"):
        require_certificate(moved, "tuned.json")
    del moved["plant"]  # the plant is bound by the digest
    with pytest.raises(DataError, match="digest"):
        require_certificate(moved, "tuned.json")
