"""The privileged causal diagnostic (baselines/privileged.py) and its section of headroom.py."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

import baselines
from baselines.mpc import DOBCMPCGains, MPCController
from baselines.privileged import PrivilegedMPC, run_privileged
from ubvms_bench import headroom
from ubvms_gym.eval.rollout import rollout, run
from ubvms_gym.eval.rounding import quantise, quantise_all
from ubvms_gym.sim.physics import earth_to_body

#: Off target, nothing acting: the true current is exactly zero throughout.
STILL = {"duration": 2.0, "initial_pose": [0.4, -0.3, 0.2], "target_pose": [0.0, 0.0, 0.0], "disturbances": []}
#: A constant oblique current from t = 0: the observer starts at d_hat = 0 and must catch up.
CURRENT = {
    "duration": 6.0,
    "initial_pose": [0.0, 0.0, 0.0],
    "target_pose": [0.0, 0.0, 0.0],
    "disturbances": [{"channel": "kinematic", "type": "constant", "axis": "xy", "magnitude": 0.3, "direction": 0.6}],
}


def _venv(n: int, **kwargs) -> gym.vector.VectorEnv:
    return gym.make_vec("UBVMS-Station-v0", num_envs=n, vectorization_mode="vector_entry_point", **kwargs)


def test_told_a_zero_current_it_is_the_mpc_without_observer_to_the_bit() -> None:
    venv = _venv(2, **STILL)
    priv = PrivilegedMPC(venv)
    a = rollout(venv, priv, [0, 1], record=(), on_step=priv.feed)
    plain = MPCController(venv.unwrapped.config, DOBCMPCGains(), observer=False)
    b = rollout(venv, plain, [0, 1], record=())
    venv.close()
    assert np.all(a[0].disturbance == 0.0)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x.action, y.action)
        assert np.abs(x.action).max() > 0.1  # it did steer back to the target


def test_the_plan_uses_the_true_current_and_its_backward_difference_in_the_body_frame() -> None:
    ctrl = PrivilegedMPC(None, rate=True)
    obs = np.zeros((2, 15))
    obs[:, 2] = [0.0, 0.7]  # headings
    d0, d1 = np.array([[0.2, -0.1, 0.01], [0.3, 0.2, 0.0]]), np.array([[0.25, -0.1, 0.02], [0.3, 0.1, 0.0]])
    ctrl.feed(0, obs, {"disturbance": d0})
    ctrl.feed(1, obs, {"disturbance": d1})
    dh, dd = np.zeros((2, 3)), np.zeros((2, 3))
    ctrl._disturbance(obs, np.zeros(2, dtype=bool), dh, dd)
    for i in range(2):
        np.testing.assert_allclose(dh[i], earth_to_body(obs[i, 2], *d1[i]), atol=1e-15)
        np.testing.assert_allclose(dd[i], earth_to_body(obs[i, 2], *((d1[i] - d0[i]) / 0.05)), atol=1e-12)
    ctrl.feed(0, obs, {"disturbance": d1})  # a reset: no rate across episodes
    ctrl._disturbance(obs, np.ones(2, dtype=bool), dh, dd)
    assert np.all(dd == 0.0)
    hold = PrivilegedMPC(None, rate=False)
    hold.feed(0, obs, {"disturbance": d0})
    hold.feed(1, obs, {"disturbance": d1})
    hold._disturbance(obs, np.zeros(2, dtype=bool), dh, dd)
    assert np.all(dd == 0.0)


def test_knowing_the_current_removes_the_observers_lag() -> None:
    (priv,) = run_privileged(None, [0], rate=False, env_kwargs=CURRENT)
    (est,) = run(lambda v: baselines.make("dobc_mpc", v), None, [0], env_kwargs=CURRENT, record=())
    d = np.array([0.3 * np.cos(0.6), 0.3 * np.sin(0.6), 0.0])
    np.testing.assert_allclose(priv.disturbance[1:], np.tile(d, (len(priv.disturbance) - 1, 1)), atol=1e-12)
    # The observer starts at d_hat = 0 and catches up within a second or so; told the current, the
    # same MPC leans into it from the first step. Measured: IAE 0.378 vs 0.440 m s, cost 0.065 vs
    # 0.080. The peak error barely moves (0.167 vs 0.188 m): the vehicle's own inertia, not the
    # estimate, sets how far a current that starts at once pushes it.
    iae = [np.trapezoid(np.hypot(t.pose_error[:, 0], t.pose_error[:, 1]), t.t) for t in (priv, est)]
    assert iae[0] < 0.9 * iae[1], iae
    assert -priv.reward.sum() < 0.9 * -est.reward.sum()


def test_it_refuses_to_plan_without_the_true_current() -> None:
    venv = _venv(1, **STILL)
    ctrl = PrivilegedMPC(venv)
    obs, _ = venv.reset(seed=0)
    with pytest.raises(RuntimeError, match="feed must run"):
        ctrl.predict(obs)
    venv.close()


def test_headroom_privileged_only_adds_its_section_and_keeps_the_oracle_rows(tmp_path, capsys) -> None:
    scen, seed = "train_s1_3dof", 2
    tr = run(lambda v: baselines.make("pid", v), scen, [seed], record=())[0]
    ret = float(sum(tr.reward.tolist()))
    results = {"scenarios": [scen], "relative_score": {"reference": {scen: "pid"}},
               "episodes": [{"entrant": "pid", "scenario": scen, "seed": seed, "return": ret}]}  # fmt: skip
    (tmp_path / "results.json").write_text(json.dumps(results))
    out = tmp_path / "hr"
    out.mkdir()
    oracle_row = {"scenario": scen, "seed": seed, "reference": "pid", "reference_cost": -ret,
                  "oracle_cost": -ret / 2, "ceiling": 2.0}  # fmt: skip
    recorded = {"settings": {"block": 4, "maxiter": 1, "eps": 1e-5}, "command": "python headroom.py (recorded)",
                "episodes": [oracle_row]}  # fmt: skip
    (out / "headroom.json").write_text(json.dumps(recorded))
    assert headroom.main(["--results", str(tmp_path), "--out", str(out), "--privileged-only"]) == 0
    record = json.loads((out / "headroom.json").read_text())
    # the recorded rows as written: quantised to 6 significant digits (ubvms_gym.eval.rounding)
    assert record["episodes"] == [quantise_all(oracle_row)] and record["command"] == "python headroom.py (recorded)"
    (row,) = record["privileged"]["episodes"]
    for variant in ("hold", "rate"):
        (tr_v,) = run_privileged(scen, [seed], rate=variant == "rate")
        assert row[f"{variant}_cost"] == quantise(-float(tr_v.reward.sum()))
        assert row[f"{variant}_score"] == quantise(quantise(-ret) / row[f"{variant}_cost"])
    md = (out / "headroom.md").read_text()
    assert "## A causal controller told the true current" in md and f"| {scen} | {row['hold_score']:.3f} |" in md
    (out / "headroom.md").unlink()
    assert headroom.main(["--out", str(out), "--render-only"]) == 0  # the section survives a redraw
    assert (out / "headroom.md").read_text() == md
    with pytest.raises(SystemExit) as exc:
        headroom.main(["--out", str(out), "--render-only", "--privileged-only"])
    assert exc.value.code == 2
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        headroom.main(["--results", str(tmp_path), "--out", str(tmp_path / "none"), "--privileged-only"])
    assert exc.value.code == 2 and "no recorded head-room run" in capsys.readouterr().err


def test_headroom_flags_an_episode_where_the_causal_controller_beats_the_oracle() -> None:
    rows = [{"scenario": "a", "seed": 0, "ceiling": 2.0}, {"scenario": "a", "seed": 1, "ceiling": 1.5}]
    priv = [
        {"scenario": "a", "seed": 0, "hold_score": 1.2, "rate_score": 1.9},  # below the ceiling
        {"scenario": "a", "seed": 1, "hold_score": 1.4, "rate_score": 1.6},  # rate beats it
    ]
    assert headroom.beaten(priv, rows) == [("a", 1, 1.6, 1.5)]
