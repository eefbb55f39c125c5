"""The non-causal oracle (baselines/oracle.py) and its head-room report (headroom.py)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize

from baselines.oracle import (
    EpisodeReplay,
    OracleSettings,
    block_means,
    controller_actions,
    knots_to_actions,
    optimise,
)
from headroom import reference_costs, summarise
from ubvms_gym.eval.rounding import quantise

#: A short, still episode at its target: the least cost is 0, with every force 0 (bias action 0).
AT_TARGET = {"duration": 1.0, "initial_pose": [0.0, 0.0, 0.0], "target_pose": [0.0, 0.0, 0.0], "disturbances": []}


def test_replaying_a_controllers_actions_gives_its_return_exactly() -> None:
    # The oracle's premise: a Gauss-Markov current, waves and sensor noise are drawn the same
    # whatever the actions, so the seeded episode is a function of the action sequence alone.
    import baselines
    from ubvms_gym.eval.rollout import run

    tr = run(lambda v: baselines.make("pid", v), "train_waves_noise", [3], record=())[0]
    replay = EpisodeReplay("train_waves_noise", 3, 2)
    try:
        costs = replay.costs(np.stack([tr.action, tr.action]))
    finally:
        replay.close()
    assert costs[0] == costs[1] == -sum(tr.reward.tolist())  # summed in the same order: equal to the bit


def test_knots_and_block_means_round_trip() -> None:
    rng = np.random.default_rng(0)
    x = rng.uniform(-1, 1, size=(2, 5, 4))
    a = knots_to_actions(x, 3, 14)  # the last knot held 2 periods, not 3
    assert a.shape == (2, 14, 16)
    np.testing.assert_allclose(block_means(a[1], 3), x[1], rtol=0, atol=1e-15)
    np.testing.assert_array_equal(a[0, :, [0, 1, 2]], -np.ones((3, 14)) * [[1.0], [1.0], [0.0]])


def test_oracle_finds_the_known_optimum_from_a_bad_start() -> None:
    # At the target with nothing acting, pushing is pure cost: the optimum is 0, forces 0.
    bad = knots_to_actions(np.full((1, 20, 4), 0.3), 1, 20)[0]
    res = optimise(None, 0, [bad], OracleSettings(block=5, maxiter=200), env_kwargs=AT_TARGET)
    assert res.start_costs[0] > 1e-3
    assert res.cost < 1e-6 * res.start_costs[0]
    np.testing.assert_allclose(res.actions[:, [3, 7, 11, 15]], 0.0, atol=2e-3)


def test_oracle_matches_a_derivative_free_optimiser_and_replays_to_its_cost() -> None:
    # An independent optimiser (Powell, no gradient) on the same few knots of a current-driven
    # episode reaches the same minimum; the result's actions replay to the cost it reports.
    kw = {**AT_TARGET, "disturbances": [{"channel": "kinematic", "type": "constant", "axis": "x", "magnitude": 0.2}]}
    settings = OracleSettings(block=10, maxiter=300)
    start = knots_to_actions(np.zeros((1, 2, 4)), 10, 20)[0]
    res = optimise(None, 0, [start], settings, env_kwargs=kw)
    replay = EpisodeReplay(None, 0, 1, kw)
    try:
        powell = minimize(lambda x: replay.costs(knots_to_actions(x.reshape(1, 2, 4), 10, 20))[0], np.zeros(8),
                          method="Powell", bounds=[(-1, 1)] * 8, options={"xtol": 1e-8, "ftol": 1e-12})  # fmt: skip
        again = replay.costs(res.actions[None])[0]
    finally:
        replay.close()
    assert res.cost < 0.9 * res.start_costs[0]
    assert res.cost == pytest.approx(powell.fun, rel=1e-4)
    assert again == res.cost


def test_two_action_sequences_see_the_same_disturbance() -> None:
    # Exogeneity itself: the true current (info) is the same under the PID's actions and under none.
    import gymnasium as gym

    import baselines

    env = gym.make_vec("UBVMS-Station-v0", num_envs=1, vectorization_mode="vector_entry_point",
                       scenario="train_waves_noise")  # fmt: skip
    ctrl, seen = baselines.make("pid", env), []
    for policy in (lambda o: ctrl.predict(o)[0], lambda o: np.zeros((1, 16))):
        obs, _ = env.reset(seed=5)
        d = []
        for _ in range(60):
            obs, _, _, _, info = env.step(policy(obs))
            d.append(info["disturbance"].copy())
        seen.append(np.array(d))
    env.close()
    assert np.abs(seen[0]).max() > 0.01  # a current acts (about 0.05 m/s here)
    np.testing.assert_array_equal(seen[0], seen[1])


def test_oracle_improves_a_start_and_pads_one_that_ended() -> None:
    # `zero` leaves the 5 m bound under train_saturation's current: its actions stop early and are
    # padded with zero-force actions to the horizon (400 steps), a valid start like any other.
    zero = controller_actions("zero", "train_saturation", 1)
    assert zero.shape == (400, 16) and np.all(zero[:, [3, 7, 11, 15]] == 0.0)
    kw = {"duration": 1.0}
    starts = [controller_actions(n, "train_s1_3dof", 1, env_kwargs=kw) for n in ("pid", "dobc_mpc")]
    res = optimise("train_s1_3dof", 1, starts, OracleSettings(maxiter=20), env_kwargs=kw)
    assert res.cost < min(res.start_costs) and res.iterations >= 1  # strictly: the optimisation improved
    assert len(res.start_block_costs) == 2
    replay = EpisodeReplay("train_s1_3dof", 1, 1, kw)
    try:
        assert replay.costs(res.actions[None])[0] == res.cost
    finally:
        replay.close()


def test_oracle_refuses_what_it_cannot_optimise() -> None:
    with pytest.raises(ValueError, match="thrust_model='fal'"):
        EpisodeReplay(None, 0, 1, {"thrust_model": "flapping"})
    with pytest.raises(ValueError, match=r"start 0 has shape \(3, 16\)"):
        optimise(None, 0, [np.zeros((3, 16))], env_kwargs=AT_TARGET)
    with pytest.raises(ValueError, match="at least one start"):
        optimise(None, 0, [], env_kwargs=AT_TARGET)
    with pytest.raises(ValueError, match="block"):
        OracleSettings(block=0)


def test_headroom_reads_the_reference_and_aggregates_by_iqm() -> None:
    results = {
        "relative_score": {"reference": {"a": "mpc"}},
        "episodes": [{"entrant": "mpc", "scenario": "a", "seed": 0, "return": -2.0},
                     {"entrant": "pid", "scenario": "a", "seed": 0, "return": -1.0}],
    }  # fmt: skip
    assert reference_costs(results) == {("a", 0): ("mpc", 2.0)}
    rows = [{"scenario": "a", "ceiling": c, "oracle_cost": 1.0, "reference_cost": c} for c in (1.0, 2.0, 3.0, 4.0)]
    s = summarise(rows)
    # IQM of four values: the mean of the middle two.
    assert s["iqm"] == pytest.approx(2.5)
    assert s["scenarios"]["a"]["median"] == pytest.approx(2.5) and s["scenarios"]["a"]["max"] == 4.0


def test_headroom_cli_writes_its_set_from_a_leaderboard_run(tmp_path, capsys) -> None:
    import json

    import baselines
    from ubvms_bench import headroom
    from ubvms_gym.eval.rollout import run

    tr = run(lambda v: baselines.make("pid", v), "train_s1_3dof", [2], record=())[0]
    ret = sum(tr.reward.tolist())
    results = {"scenarios": ["train_s1_3dof"], "relative_score": {"reference": {"train_s1_3dof": "pid"}},
               "episodes": [{"entrant": "pid", "scenario": "train_s1_3dof", "seed": 2, "return": ret}]}  # fmt: skip
    (tmp_path / "results.json").write_text(json.dumps(results))
    out = tmp_path / "hr"
    args = ["--results", str(tmp_path), "--seeds", "2", "--block", "20", "--maxiter", "3", "--out", str(out)]
    assert headroom.main([*args, "--no-progress"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["headroom.json", "headroom.md", "headroom.png"]
    (row,) = json.loads((out / "headroom.json").read_text())["episodes"]
    # costs and ceiling as recorded: quantised to 6 significant digits (ubvms_gym.eval.rounding)
    assert row["reference_cost"] == quantise(-ret) and row["starts"]["pid"] == pytest.approx(-ret, rel=1e-5)
    assert row["oracle_cost"] <= row["starts"]["pid"]
    assert row["ceiling"] == quantise(row["reference_cost"] / row["oracle_cost"])
    md = (out / "headroom.md").read_text()
    assert "| train_s1_3dof | `pid` |" in md and "block 20, at most 3 L-BFGS-B" in md
    (out / "headroom.md").unlink()
    assert headroom.main(["--out", str(out), "--render-only"]) == 0  # from the json alone, no oracle run
    assert (out / "headroom.md").read_text() == md
    with pytest.raises(SystemExit) as exc:
        headroom.main(["--results", str(tmp_path), "--seeds", "5", "--out", str(tmp_path / "x"), "--no-progress"])
    assert exc.value.code == 2 and "no best-classical episode for [('train_s1_3dof', 5)]" in capsys.readouterr().err
