"""The one tuning API (fricjax.tune.tune): every method on one problem returns one TuneResult
whose cost is what the objective measures at its coordinates, within its budget, certified and
below its start; the one cost (fricjax.tune.cost) against the formulas it replaced; the one
plant draw (fricjax.tune.draw_plants) for the built-in and an identified spec; the fair
comparison's tuner on a toy evaluator. Short trajectories, small budgets."""

import math
import sys
import time

import jax.numpy as jnp
import numpy as np
import pytest
from fricjax.tune import (
    TuneResult,
    TuneSettings,
    build_problem,
    draw_plants,
    plant_joints,
    scale_problem,
    tune,
)
from fricjax.tune.cost import CHATTER_SMOOTH, CHATTER_WEIGHT, chatter_hinge, penalized

from fricjax.controllers import TABLE2_PD, PDGains
from fricjax.errors import ParameterError, SpecError
from fricjax.plant import paper_joint

JOINT = paper_joint()
START = TABLE2_PD._replace(ff_inertia=0.01)
KP_MAX = 1.6 * float(TABLE2_PD.kp)


def kp_certificate(gains_list):
    """A certificate with a margin: kp below 1.6 x Table II's."""
    m = np.array([1.0 - float(g.kp) / KP_MAX for g in gains_list])
    return m > 0, m


@pytest.fixture(scope="module")
def problem():
    from fricjax.reference import paper_reference

    return build_problem(JOINT, start=START, params=["kp", "kd"], plants=2, starts=2,
                         reference=paper_reference(duration=1.0),
                         settings=TuneSettings(steps=3), certificate=kp_certificate)  # fmt: skip


def _measured_cost(problem, x):
    e = problem.objective.evaluate(jnp.asarray(np.atleast_2d(x)), jnp.zeros(1, int))
    return float(e.cost[0])


@pytest.mark.parametrize("method", ["trust-region", "nelder-mead", "cma"])
def test_every_method_one_result_certified_and_below_its_start(problem, method):
    if method == "cma":
        pytest.importorskip("cma")
    kw = {} if method == "trust-region" else {"budget": 24}
    if method == "cma":
        kw["popsize"] = 6
    res = tune(problem, method, **kw)
    assert isinstance(res, TuneResult) and res.method == method
    assert res.cost_final < res.cost_initial  # better than its start
    assert kp_certificate([res.gains])[0][0]  # the result passes the certificate
    # the reported cost is what the objective measures at the reported coordinates
    assert _measured_cost(problem, res.x) == pytest.approx(res.cost_final, rel=1e-12)
    if method != "trust-region":
        assert res.n_sims <= 24 and len(res.history) == res.n_sims
        assert res.cost_initial == pytest.approx(_measured_cost(problem, problem.x_starts[0]))


def test_cma_draws_from_its_own_generator():
    """CMA-ES's samples come from its own generator (derivative_free.own_randn), not numpy's
    global state: the same seed gives the same population whatever else draws from numpy in
    between (the race and the benchmark run several searches side by side)."""
    cma = pytest.importorskip("cma")
    from fricjax.tune.derivative_free import own_randn

    def first_population():
        es = cma.CMAEvolutionStrategy(np.zeros(4), 0.3, {"randn": own_randn(1), "verbose": -9})
        np.random.rand(7)  # noqa: NPY002 - another user of the global state, on purpose
        return np.array(es.ask())

    np.testing.assert_array_equal(first_population(), first_population())


def test_certificate_given_to_tune_replaces_the_problems(problem):
    res = tune(problem, "nelder-mead", budget=12, certificate=None)
    assert res.n_lmi == 0
    res = tune(problem, "nelder-mead", budget=12)
    assert res.n_lmi >= 1


def test_bad_method_and_keywords_fail_in_one_line(problem):
    with pytest.raises(SpecError, match="^method: expected one of"):
        tune(problem, "newton")
    with pytest.raises(SpecError, match="^budget: expected None for the trust region"):
        tune(problem, budget=10)
    with pytest.raises(SpecError, match="^keywords: expected none of the trust region's"):
        tune(problem, "nelder-mead", budget=10, checkpoint="x.json")
    p = scale_problem(lambda g: (np.ones(1), np.zeros(1), np.zeros(1, bool)), START, ("kp",),
                      bound=1.0)  # fmt: skip
    with pytest.raises(SpecError, match="^method: expected 'nelder-mead' or 'cma'"):
        tune(p)


def test_cma_missing_names_the_fix(monkeypatch):
    monkeypatch.setitem(sys.modules, "cma", None)  # import cma raises ImportError
    p = scale_problem(lambda g: (np.ones(1), np.zeros(1), np.zeros(1, bool)), START, ("kp",),
                      bound=1.0)  # fmt: skip
    with pytest.raises(ParameterError, match=r"pip install cma"):
        tune(p, "cma")


# ---------------------------------------------------------------- the fair comparison's tuner


def test_scale_problem_bound_on_every_plant():
    """A toy evaluator: rms = |3 - kp| per plant, chatter grows with the gain; the bound must
    hold on the worst plant. The best feasible gain sits on the bound of the worst plant."""
    calls = []
    scales = np.array([1.0, 1.5])  # plant 2 chatters 1.5x more

    def ev(g):
        calls.append(g.kp)
        rms = np.abs(scales * 0 + (3.0 - g.kp)) + 1e-3
        return rms, 0.001 * g.kp * scales, np.zeros(2, bool)

    p = scale_problem(ev, PDGains(1.0, 0.1), ("kp",), bound=0.003, starts=(0.0,), budget=40)
    res = tune(p, "nelder-mead")
    assert len(calls) <= 40 and res.n_sims == len(calls)
    assert res.chatter_plants.max() <= 0.003 + 1e-15
    assert res.gains.kp == pytest.approx(2.0, rel=2e-2)  # 0.001 * kp * 1.5 <= 0.003
    # its cost: the mean RMS (under the bound, no penalty), the plants' figures its own
    assert res.cost_final == pytest.approx(np.mean(res.rms_plants), rel=1e-15)


def test_scale_problem_refuses_unknown_fields_and_a_tiny_budget():
    ev = lambda g: (np.ones(1), np.zeros(1), np.zeros(1, bool))  # noqa: E731
    with pytest.raises(ParameterError, match="^fields: expected fields of PDGains"):
        scale_problem(ev, START, ("kq",), bound=1.0)
    with pytest.raises(ParameterError, match="^budget: expected an integer >= 4"):
        scale_problem(ev, START, ("kp",), bound=1.0, starts=(0.0, 1.0), budget=3)


# ---------------------------------------------------------------- the one cost


def test_one_cost_is_the_formulas_it_replaced():
    rng = np.random.default_rng(0)
    for rms, ch, bound in zip(rng.uniform(1e-5, 1e-3, 50), rng.uniform(0, 4e-3, 50), [2e-3] * 50):
        old = rms * (1.0 + 100.0 * (ch / bound - 1.0)) if ch > bound else rms  # the comparison's
        assert penalized(float(rms), float(ch) / bound, 0.0) == old  # bit for bit
        x = ch / bound - 1.0  # the gradient tuner's: the hinge rounded over CHATTER_SMOOTH
        smooth = 0.0 if x <= 0 else (x * x / (2 * CHATTER_SMOOTH) if x < CHATTER_SMOOTH
                                     else x - CHATTER_SMOOTH / 2)  # fmt: skip
        assert float(penalized(rms, ch / bound)) == pytest.approx(
            rms * (1 + CHATTER_WEIGHT * smooth), rel=1e-14
        )
    assert float(chatter_hinge(-0.5)) == 0.0 and chatter_hinge(0.5, 0.0) == 0.5


# ---------------------------------------------------------------- the one plant draw


def test_draw_plants_nominal_first_and_disjoint_from_heldout():
    from fricjax import sweep as sw

    p = draw_plants(JOINT, 4, seed=1)
    nom = [sw.nominal_value(JOINT, n) for n in p.names]
    np.testing.assert_allclose(p.values[0], nom)
    held = sw.draw_samples(sw.default_spec(), 8, seed=0)
    assert not any(np.allclose(v, h) for v in p.values[1:] for h in held)
    np.testing.assert_allclose(p.values[1:], sw.draw_samples(sw.default_spec(), 3, seed=1))
    # the joints are the sweep's perturb of those rows, the nominal one the joint itself
    js = plant_joints(JOINT, 4, seed=1)
    assert js[0] is JOINT and len(js) == 4
    k = p.names.index("inertia")
    assert [float(j.inertia) for j in js[1:]] == [float(v) for v in p.values[1:, k]]
    with pytest.raises(ParameterError, match="^plants: expected an integer >= 1"):
        draw_plants(JOINT, 0)


def test_draw_plants_from_an_identified_spec():
    """A rigid joint with other inertia and encoder: the identified spec draws only what was
    identified (the default spec's link inertia would be refused)."""
    from fricjax.sensor import Sensor
    from fricjax.sweep.specs import identified_spec

    j = JOINT._replace(transmission=None, inertia=0.003, sensor=Sensor(4096, 150.0))
    p = draw_plants(j, 5, spec=identified_spec({}), seed=2)
    assert "link_inertia" not in p.names and p.values.shape[0] == 5
    assert np.all(np.abs(p.values[1:, p.names.index("inertia")] / 0.003 - 1) <= 0.2 + 1e-12)
    with pytest.raises(SpecError):
        draw_plants(j, 2)  # the built-in spec perturbs a transmission this joint lacks
    assert math.isfinite(float(plant_joints(j, 3, spec=identified_spec({}))[2].inertia))


# ---------------------------------------------------------------- the fair comparison's starts


def test_comparison_starts_from_seeds_and_their_file_round_trips(tmp_path):
    """v2's starts come from seeds (recomputed by seed_gains, or the shipped run's), never
    from a file of another procedure: every entry's fields exist, its feed-forward is the
    joint's nominal model, and the seeds written and read back are the same gains."""
    from fricjax.compare import SEEDS_PATH, fair_starts, load_seeds, save_seeds, v2_starts
    from fricjax.plant import total_inertia

    seeds = load_seeds()
    assert set(seeds) == {"pd", "dob", "proposed"}
    starts = v2_starts(JOINT, seeds)
    J = float(total_inertia(JOINT))
    for name, (g, fields, _order) in starts.items():
        assert set(fields) <= set(g._fields), name
        if hasattr(g, "ff_inertia"):
            assert float(g.ff_inertia) == J, name
    assert starts["pd"][0].kp == seeds["pd"].kp and starts["dob_o1"][0].inertia == J
    save_seeds(tmp_path / "tuned_gains.json", seeds)
    back = load_seeds(tmp_path / "tuned_gains.json")
    from fricjax.controllers import gains_to_dict

    assert all(gains_to_dict(back[k]) == gains_to_dict(seeds[k]) for k in seeds)
    # a start of the seed stage is Table II's gains (fields tuned per family)
    assert set(fair_starts(JOINT)) == set(seeds) and SEEDS_PATH.name == "tuned_gains.json"


def test_comparison_tuning_scores_what_each_plant_measures_alone():
    """The comparison's tuner (fricjax.compare.tune_entry) on 2 training plants: its per-plant
    RMS and chatter are those of each plant simulated alone (the sweep's perturb of the joint,
    its own noise key), and its cost is their mean RMS (feasible: under the bound)."""
    import jax

    from fricjax.compare import tune_entry
    from fricjax.controllers import controller_for
    from fricjax.metrics import chatter, default_chatter_bound
    from fricjax.reference import paper_reference
    from fricjax.simulate import rms_error, simulate
    from fricjax.sweep.sampling import perturb

    ref = paper_reference(duration=1.0)
    pl = draw_plants(JOINT, 2, seed=1)
    bound = default_chatter_bound(JOINT)
    res = tune_entry(JOINT, controller_for(START), ref, pl, START, ("kp", "kd"), budget=6,
                     bound=bound, starts=(0.0,))  # fmt: skip
    assert res.n_sims <= 6 and res.rms_plants.shape == (2,)
    for i in range(2):
        j = perturb(JOINT, dict(zip(pl.names, map(float, pl.values[i]))))
        tr = simulate(j, controller_for(START), res.gains, ref, key=jax.numpy.asarray(pl.keys[i]))
        assert float(rms_error(tr)) == pytest.approx(res.rms_plants[i], rel=1e-9)
        assert float(chatter(tr)) == pytest.approx(res.chatter_plants[i], rel=1e-9)
    assert res.chatter_plants.max() <= bound
    assert res.cost_final == pytest.approx(float(np.mean(res.rms_plants)), rel=1e-15)


def test_tune_cli_default_is_best_and_certified(tmp_path, capsys):
    """``fricjax tune`` with no --method runs ``best`` in --seconds: its summary names the race
    and the written gains pass the sampled certificate (recomputed here); --steps bounds its
    trust-region phases."""
    from fricjax import formats
    from fricjax.app.cli import main
    from fricjax.design.lmi_sampled import certify_sampled
    from fricjax.design.sampled_model import default_box
    from fricjax.design.synthesize import controller_from_json

    out = tmp_path / "t.json"
    argv = ["tune", "--seconds", "6", "--steps", "2", "--duration", "1.5", "--out", str(out),
            "--no-progress"]  # fmt: skip
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "best (trust-region, cma, nelder-mead raced" in text
    assert "the result certified" in text
    t = formats.read("tuned", out)
    assert t["cost_final"] <= t["cost_initial"]
    # the summary gives the cost's change beside the RMS's, each in its own direction
    c0, c1 = t["cost_initial"], t["cost_final"]
    assert f"cost {c0:.4g} -> {c1:.4g} ({100 * (1 - c1 / c0):.1f}% lower)" in text
    assert certify_sampled("proposed", controller_from_json(t), paper_joint(), default_box()).ok


def test_tune_cli_method_nelder_mead_restores_and_certifies(tmp_path, capsys):
    """``fricjax tune --method nelder-mead``: Table II's start (outside the certified set) is
    restored as the trust region restores it, the written gains pass the sampled certificate
    (recomputed here), and the flags of the other method are refused in one line."""
    from fricjax import formats
    from fricjax.app.cli import main
    from fricjax.controllers.presets import table2_proposed
    from fricjax.design.lmi_sampled import certify_sampled
    from fricjax.design.sampled_model import default_box
    from fricjax.design.synthesize import controller_from_json

    out = tmp_path / "t.json"
    argv = ["tune", "--method", "nelder-mead", "--budget", "8", "--duration", "1.5",
            "--out", str(out), "--no-progress"]  # fmt: skip
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "nelder-mead, 8 evaluations, the result certified" in text
    g = controller_from_json(formats.read("tuned", out))
    assert certify_sampled("proposed", g, paper_joint(), default_box()).ok
    assert not certify_sampled("proposed", table2_proposed(paper_joint()), paper_joint(),
                               default_box()).ok  # fmt: skip
    assert main(["tune", "--method", "cma", "--resume", "--out", str(out)]) == 2
    assert main(["tune", "--budget", "5", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "--resume" in err and "--budget" in err and "Traceback" not in err
    assert main(["tune", "--method", "best", "--budget", "5", "--out", str(out)]) == 2
    assert main(["tune", "--method", "trust-region", "--seconds", "5", "--out", str(out)]) == 2
    assert main(["tune", "--method", "best", "--resume", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("--method best") >= 2 and "--seconds" in err and "Traceback" not in err


# ------------------------------------------------- method="best", the restored start, >= 0 fields


def test_best_is_certified_and_no_worse_than_the_trust_region_alone(problem):
    """method="best" (the trust region, CMA-ES and Nelder-Mead race from one certified start, one
    budget): its result passes the certificate, its cost is what the objective measures there,
    and it is no higher than the trust region's own result on the same problem (the trust
    region converges within its share here, on the same path as alone, and the better of the
    two wins); each search's entries are labelled."""
    alone = tune(problem)
    res = tune(problem, "best", seconds=8.0, popsize=6)
    assert res.method.startswith("best (trust-region, cma, nelder-mead raced")
    assert {h["phase"] for h in res.history} == {"trust-region", "cma", "nelder-mead"}
    assert kp_certificate([res.gains])[0][0]
    assert _measured_cost(problem, res.x) == pytest.approx(res.cost_final, rel=1e-12)
    assert res.cost_final <= alone.cost_final * (1 + 1e-12)
    assert res.cost_final < res.cost_initial
    with pytest.raises(SpecError, match="^seconds: expected None unless method='best'"):
        tune(problem, "nelder-mead", budget=10, seconds=5.0)
    with pytest.raises(SpecError, match="^budget: expected None for method='best'"):
        tune(problem, "best", budget=10)


class _RestoringCertificate:
    """kp below 0.8 x Table II's (so the start fails), with a ``restore`` that returns three
    certified points in this order: the second is the cheapest on the problem."""

    def __init__(self, X):
        self.X = X

    def __call__(self, gains_list):
        m = np.array([1.0 - float(g.kp) / (0.8 * float(TABLE2_PD.kp)) for g in gains_list])
        return m > 0, m

    def restore(self, x):
        return self.X, 1, None, "ok"


def test_derivative_free_and_trust_region_restore_to_the_same_cheapest_point(problem):
    """The restored start is the cheapest of restore's points (optimizer.best_of) for the
    derivative-free methods as for the trust region, not restore's first."""
    from fricjax.tune.optimizer import best_of

    X = np.array([[math.log(0.3), 0.0], [math.log(0.7), 0.2], [math.log(0.5), -0.3]])
    costs = [_measured_cost(problem, x) for x in X]
    want = X[int(np.argmin(costs))]
    assert not np.array_equal(want, X[0])  # the first is not the cheapest: a real choice
    np.testing.assert_array_equal(best_of(problem.objective, X, 0, 1), want)
    np.testing.assert_array_equal(best_of(problem.objective, X, 0, 2), want)  # padded batches
    cert = _RestoringCertificate(X)
    nm = tune(problem, "nelder-mead", budget=4, certificate=cert)
    np.testing.assert_array_equal(nm.history[0]["x"], want)
    tr = tune(problem, certificate=cert)
    assert tr.cost_initial == pytest.approx(min(costs), rel=1e-12)


def test_zero_nonneg_field_gets_an_abs_coordinate_that_stays_nonnegative():
    """tune --fields with a zero-valued field that must be >= 0 (ff_viscous = 0): the "abs"
    coordinate, |x| >= 0 for every x, 0 at the start, slope 1 there; a signed field stays
    linear."""
    import jax
    from fricjax.tune.coordinates import Param, layout, pack, unpack

    from fricjax.controllers import dob_gains

    g = dob_gains(100.0, 0.5, 0.01, 0.02, 5.0)  # ff_viscous = 0
    lay = layout(g, ["kp", "ff_viscous"])
    assert lay.params == (Param("kp", "log"), Param("ff_viscous", "abs"))
    x0 = pack(g, lay)
    assert float(unpack(g, lay, jnp.asarray(x0)).ff_viscous) == 0.0
    for xv in (-0.3, -1e-9, 0.0, 0.4):
        assert float(unpack(g, lay, jnp.asarray([0.0, xv])).ff_viscous) == abs(xv)
    slope = jax.grad(lambda x: unpack(g, lay, x).ff_viscous)(jnp.asarray(x0))
    assert float(slope[1]) == 1.0
    # a field of no nonneg declaration keeps the linear coordinate
    from fricjax.controllers import table2_proposed

    gp = table2_proposed(JOINT)._replace(l=jnp.zeros(7))
    assert layout(gp, ["l"]).params == (Param("l", "linear"),)


def test_race_turns_go_to_the_search_still_improving():
    """method="best"'s turns (fricjax.tune.portfolio._Race) with a fake clock, two searches in
    threads: each turn costs its search 1 s; "flat" falls fast to 1/3 in 3 s and stops there,
    "steady" falls by 10 % a turn (0.59 at 5 s: behind, but projected to 0.02 at the end).
    Equal shares until both are judged (a sixth of the budget: 5 s), then the flat one cedes
    every turn; the two clocks add up to the budget and the race then stops both (the fake
    clock makes this exact)."""
    import threading

    from fricjax.tune.portfolio import _Race

    now = [0.0]
    race = _Race(["flat", "steady"], 30.0, lambda: now[0], 1 / 3)

    def search(name, cost_at):
        def body():
            race.enter(name)
            k = 0
            while True:
                now[0] += 1.0  # this turn's work (one search runs at a time)
                k += 1
                race.report(name, cost_at(k))
                if race.hand_over(name):
                    break
            race.leave(name)

        return threading.Thread(target=body, daemon=True)

    threads = [search("flat", lambda k: 1.0 / min(k, 3)), search("steady", lambda k: 0.9**k)]
    for th in threads:
        th.start()
    for th in threads:
        th.join(10)
    assert not any(th.is_alive() for th in threads)
    assert sum(race.used.values()) == pytest.approx(30.0)
    assert race.used == {"flat": 5.0, "steady": 25.0}  # flat judged at 5 s, then cedes
    assert race.rate("flat") == 0.0 and race.rate("steady") > 0


def test_race_of_three_gives_the_time_to_the_lowest_projection():
    """Three searches (fake clock, 1 s a turn, budget 30 s, judged at 5 s): "flat" stops at
    1/3, "slow" falls by 2 % a turn, "steady" by 10 %. Equal turns until all three are judged
    (15 s), then every turn goes to the lowest projected cost: "steady" (0.59 at 5 s, projected
    to 0.02 at the end) against "slow" (0.90, projected to 0.6) and "flat" (1/3, rate 0)."""
    import threading

    from fricjax.tune.portfolio import _Race

    now = [0.0]
    race = _Race(["flat", "slow", "steady"], 30.0, lambda: now[0], 1 / 3)
    laws = {"flat": lambda k: 1.0 / min(k, 3), "slow": lambda k: 0.98**k,
            "steady": lambda k: 0.9**k}  # fmt: skip

    def body(name):
        race.enter(name)
        k = 0
        while True:
            now[0] += 1.0
            k += 1
            race.report(name, laws[name](k))
            if race.hand_over(name):
                break
        race.leave(name)

    threads = [threading.Thread(target=body, args=(n,), daemon=True) for n in laws]
    for th in threads:
        th.start()
    for th in threads:
        th.join(10)
    assert not any(th.is_alive() for th in threads)
    assert race.used == {"flat": 5.0, "slow": 5.0, "steady": 20.0}


def test_race_ends_when_a_search_fails():
    """A search that raises ends the race: the other stops at its next hand-over (no search
    goes on in the background) and run_best's caller gets the error."""
    import threading

    from fricjax.tune.portfolio import _Race, _raced

    race, errors, turns = _Race(["bad", "good"], 1e9, time.perf_counter, 1 / 3), [], []

    def bad():
        raise ValueError("bad search")

    def good():
        while not race.hand_over("good"):
            turns.append(1)

    threads = [threading.Thread(target=_raced(race, n, f, errors)) for n, f in
               (("bad", bad), ("good", good))]  # fmt: skip
    for th in threads:
        th.start()
    for th in threads:
        th.join(10)
    assert not any(th.is_alive() for th in threads)
    assert [str(e) for e in errors] == ["bad search"] and turns == []
