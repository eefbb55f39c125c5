"""The leaderboard's relative score on hand-built rows, checked against hand and NumPy values."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
from ubvms_bench import leaderboard  # noqa: E402
from ubvms_gym.eval.rounding import quantise  # noqa: E402

# Returns per (entrant, scenario) for evaluation seeds 0 and 1. Classical: A, B. Learned: L, two
# training seeds. zero has the lowest cost of all, but is no classical entrant.
RETURNS = {
    ("A", "s1"): (-1.0, -3.0),  # mean cost 2: the best classical on s1 ...
    ("B", "s1"): (-2.0, -2.5),  # ... though B is cheaper on seed 1 (mean 2.25)
    ("A", "s2"): (-4.0, -4.0),  # mean 4
    ("B", "s2"): (-2.0, -5.0),  # mean 3.5: the best classical on s2
    ("L__s0", "s1"): (-0.5, -3.0),
    ("L__s0", "s2"): (-3.5, -5.0),
    ("L__s1", "s1"): (-2.0, -6.0),
    ("L__s1", "s2"): (-1.75, -10.0),
    ("zero", "s1"): (-0.1, -0.1),
    ("zero", "s2"): (-0.1, -0.1),
}
CLASSICAL = ["A", "B"]
# By hand: the reference costs are A's on s1 (1, 3) and B's on s2 (2, 5).
EXPECTED = {
    "A": [1 / 1, 3 / 3, 2 / 4, 5 / 4],
    "B": [1 / 2, 3 / 2.5, 2 / 2, 5 / 5],
    "L__s0": [1 / 0.5, 3 / 3, 2 / 3.5, 5 / 5],
    "L__s1": [1 / 2, 3 / 6, 2 / 1.75, 5 / 10],
    "zero": [10.0, 30.0, 20.0, 50.0],
}


def _rows() -> list[dict]:
    return [
        {"entrant": e, "scenario": s, "seed": k, "return": ret[k]}
        for e in ("A", "B", "L__s0", "L__s1", "zero")
        for s in ("s1", "s2")
        for k, ret in [(0, RETURNS[(e, s)]), (1, RETURNS[(e, s)])]
    ]


def _iqm_by_hand(m: np.ndarray) -> float:
    x = np.sort(m.ravel())
    cut = int(0.25 * x.size)  # scipy's trim_mean cuts floor(25 %) of the values from each end
    return float(x[cut : x.size - cut].mean())


def _p_improvement_by_hand(m: np.ndarray, ref: np.ndarray) -> float:
    per_episode = []
    for j in range(m.shape[1]):
        wins = [1.0 if x > y else 0.5 if x == y else 0.0 for x in m[:, j] for y in ref[:, j]]
        per_episode.append(sum(wins) / len(wins))
    return float(np.mean(per_episode))


def test_relative_score_per_episode_is_the_hand_computed_ratio_to_the_lowest_mean_cost_classical() -> None:
    rows = _rows()
    ref, scores = leaderboard.relative_scores(rows, CLASSICAL)
    assert ref == {"s1": "A", "s2": "B"}  # lowest mean cost, not the per-episode minimum; zero excluded
    by_entrant: dict[str, list[float]] = {}
    for r, x in zip(rows, scores):
        by_entrant.setdefault(r["entrant"], []).append(x)
    for name, want in EXPECTED.items():
        np.testing.assert_allclose(by_entrant[name], want, rtol=1e-15, err_msg=name)
    # the reference scores exactly 1 in each of its scenario's episodes
    assert [x for r, x in zip(rows, scores) if r["entrant"] == ref[r["scenario"]]] == [1.0] * 4


def test_the_classical_set_is_computed_and_grows_with_a_new_baseline() -> None:
    rows = _rows() + [{"entrant": "C", "scenario": "s2", "seed": k, "return": -1.0} for k in (0, 1)]
    rows += [{"entrant": "C", "scenario": "s1", "seed": k, "return": -9.0} for k in (0, 1)]
    assert leaderboard.best_classical(rows, [*CLASSICAL, "C"]) == {"s1": "A", "s2": "C"}
    assert leaderboard.best_classical(rows, ["B"]) == {"s1": "B", "s2": "B"}
    with pytest.raises(ValueError, match="no classical entrant on scenario 's1'"):
        leaderboard.best_classical(rows, ["nobody"])


def test_score_matrix_has_one_row_per_training_seed_and_iqm_and_p_improvement_match_numpy() -> None:
    rows = _rows()
    _, scores = leaderboard.relative_scores(rows, CLASSICAL)
    mats = leaderboard.score_matrices(rows, scores)
    assert sorted(mats) == ["A", "B", "L", "zero"]
    np.testing.assert_allclose(mats["L"], [EXPECTED["L__s0"], EXPECTED["L__s1"]], rtol=1e-15)
    assert mats["A"].shape == (1, 4)
    ref = np.ones((1, 4))
    est = leaderboard.interval_estimates({"L": mats["L"], "A": mats["A"]}, ref)
    # IQM of the 8 values 0.5, 0.5, 0.5, 4/7, 1, 1, 8/7, 2: the mean of the middle four
    assert est["L"]["iqm"] == pytest.approx((0.5 + 4 / 7 + 1 + 1) / 4, rel=1e-12)
    assert est["L"]["iqm"] == pytest.approx(_iqm_by_hand(mats["L"]), rel=1e-12)
    # P(L > ref): per episode 1/2 (2 > 1, 0.5 < 1), 1/4 (a tie, a loss), 1/2, 1/4
    assert est["L"]["p_improvement"] == pytest.approx(0.375, abs=1e-12)
    assert est["L"]["p_improvement"] == pytest.approx(_p_improvement_by_hand(mats["L"], ref), abs=1e-12)
    assert est["A"]["p_improvement"] == pytest.approx(_p_improvement_by_hand(mats["A"], ref)) == 0.5
    assert est["L"]["training_seeds"] == 2 and est["A"]["training_seeds"] == 1
    # the reference against itself: every episode a tie
    assert leaderboard.interval_estimates({"ref": ref}, ref)["ref"]["p_improvement"] == 0.5


def test_bootstrap_interval_contains_the_point_is_reproducible_and_independent_of_other_entrants() -> None:
    m = np.random.default_rng(7).uniform(0.5, 1.5, size=(3, 40))
    other = np.random.default_rng(8).uniform(0.0, 1.0, size=(1, 40))
    ref = np.ones((1, 40))
    state = np.random.get_state()
    a = leaderboard.interval_estimates({"m": m}, ref, reps=500)
    b = leaderboard.interval_estimates({"o": other, "m": m}, ref, reps=500)
    c = leaderboard.interval_estimates({"m": m}, ref, reps=500, seed=1)
    assert a["m"] == b["m"]  # same seed: the same interval, whatever comes before it
    lo, hi = a["m"]["ci"]
    assert lo < a["m"]["iqm"] < hi and hi - lo > 0.01
    assert c["m"]["ci"] != a["m"]["ci"] and c["m"]["iqm"] == a["m"]["iqm"]  # another seed, another interval
    one = leaderboard.interval_estimates({"o": other}, ref, reps=500)["o"]
    assert one["ci"][0] < one["iqm"] < one["ci"][1]  # one training seed still has an interval
    np.testing.assert_array_equal(np.random.get_state()[1], state[1])  # the global generator is put back


def test_cost_sign_guard_floors_the_cost_and_rejects_a_non_finite_return() -> None:
    floor = leaderboard.COST_FLOOR
    assert leaderboard.episode_cost(-2.5) == 2.5
    assert leaderboard.episode_cost(0.0) == leaderboard.episode_cost(0.3) == floor
    rows = [
        {"entrant": "A", "scenario": "s", "seed": 0, "return": -2.0},
        {"entrant": "A", "scenario": "s", "seed": 1, "return": 0.5},  # a positive return: cost floored
        {"entrant": "L", "scenario": "s", "seed": 0, "return": 0.2},
        {"entrant": "L", "scenario": "s", "seed": 1, "return": 0.0},
    ]
    _, scores = leaderboard.relative_scores(rows, ["A"])
    assert scores == [1.0, 1.0, 2.0 / floor, 1.0]  # floored over floored is parity
    with pytest.raises(ValueError, match="return nan is not finite"):
        leaderboard.episode_cost(math.nan)


def test_seeded_model_names_group_into_one_configuration_and_a_mixed_set_is_refused() -> None:
    assert leaderboard.configuration("ppo_residual__s12") == ("ppo_residual", 12)
    assert leaderboard.configuration("ppo_residual") == ("ppo_residual", None)
    assert leaderboard.configuration("a__sx") == ("a__sx", None)
    leaderboard.check_configurations(["ppo__s0", "ppo__s1", "pid"])
    with pytest.raises(ValueError, match=r"entrant\(s\) \['ppo'\] also have seeded models"):
        leaderboard.check_configurations(["ppo", "ppo__s1"])
    agg = leaderboard.aggregate(
        [{**r, **dict.fromkeys(leaderboard.METRICS, 1.0), "return": r["return"]} for r in _rows()]
    )
    assert list(agg) == ["A", "B", "L", "zero"] and agg["L"]["return"]["n_total"] == 8
    assert agg["L"]["return"]["mean"] == pytest.approx(np.mean(RETURNS[("L__s0", "s1")] + RETURNS[("L__s0", "s2")]
        + RETURNS[("L__s1", "s1")] + RETURNS[("L__s1", "s2")]))  # fmt: skip


def test_markdown_shows_the_iqm_interval_and_p_improvement_or_a_dash_without_classical_entrants() -> None:
    rows = [{**r, **dict.fromkeys(leaderboard.METRICS, 1.0), "return": r["return"]} for r in _rows()]
    agg = leaderboard.aggregate(rows)
    rel, _ = leaderboard.relative_summary(rows, CLASSICAL)
    md = leaderboard.markdown(agg, rows, "custom", [0, 1], {}, rel)
    e = rel["entrants"]["L"]
    cells = f"{e['iqm']:.3f} [{e['ci'][0]:.3f}, {e['ci'][1]:.3f}] (2 seeds) | 0.38 |"
    assert any(line.startswith("| ") and "`L`" in line and line.endswith(cells) for line in md.splitlines())
    assert (
        "relative score IQM [95% CI] (↑) | P(improvement) (↑) |" in md
        and "Best classical (lowest mean cost): `A` on s1; `B` on s2." in md
    )
    none, scores = leaderboard.relative_summary(rows, ["nobody"])
    assert none is None and scores == [None] * len(rows)
    assert "| — | — |" in leaderboard.markdown(agg, rows, "custom", [0, 1], {}, None)


@pytest.mark.slow
def test_leaderboard_cli_writes_the_relative_score_to_every_output(tmp_path: Path) -> None:
    out = tmp_path / "lb"
    cmd = [sys.executable, str(ROOT / "leaderboard.py"), "--scenarios", "test_s1_3dof", "test_gm_current",
           "--seeds", "2", "--out", str(out), "--entrants", "zero", "pid", "dobc_antsmc", "--no-progress"]  # fmt: skip
    res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert (out / "relative_score.png").stat().st_size > 0
    with open(out / "results.csv") as f:
        rows = list(csv.DictReader(f))
    data = json.loads((out / "results.json").read_text())
    rel = data["relative_score"]
    assert rel["classical"] == ["pid", "dobc_antsmc"] and set(rel["entrants"]) == {"zero", "pid", "dobc_antsmc"}
    # recompute each episode's score from the CSV's returns
    cost = {(r["entrant"], r["scenario"], r["seed"]): max(-float(r["return"]), 1e-6) for r in rows}
    for r in rows:
        want = (
            cost[(rel["reference"][r["scenario"]], r["scenario"], r["seed"])]
            / cost[(r["entrant"], r["scenario"], r["seed"])]
        )
        assert float(r["relative_score"]) == quantise(want)  # from the CSV's quantised returns, quantised
    by_json = {(e["entrant"], e["scenario"], e["seed"]): e["relative_score"] for e in data["episodes"]}
    assert all(by_json[(r["entrant"], r["scenario"], int(r["seed"]))] == float(r["relative_score"]) for r in rows)
    zero = rel["entrants"]["zero"]
    assert zero["iqm"] < 0.2 and zero["p_improvement"] == 0.0  # doing nothing is never cheaper here


def test_cli_refuses_a_plain_and_a_seeded_model_of_one_configuration_with_exit_2(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    found = [leaderboard.Entrant(n, lambda env: None, source=f"models/{n}.pt") for n in ("ppo", "ppo__s1")]
    monkeypatch.setattr(leaderboard, "agent_entrants", lambda models, allow_pickle=False: found)
    monkeypatch.setattr(leaderboard, "score", lambda *a, **k: pytest.fail("scored before the check"))
    with pytest.raises(SystemExit) as exc:
        leaderboard.main(["--models", str(tmp_path), "--out", str(tmp_path / "lb"), "--no-progress"])
    assert exc.value.code == 2
    assert "entrant(s) ['ppo'] also have seeded models NAME__sK" in capsys.readouterr().err
    assert not (tmp_path / "lb").exists()


def test_the_progress_bar_estimates_from_the_first_result_on(monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    # A fake clock: the first job takes 100 s (a cold compile), each later one 1 s.
    now = [0.0]
    monkeypatch.setattr("tqdm.std.time", lambda: now[0])
    jobs = list(range(10))
    for k in leaderboard.progress_bar(jobs, desc="t", mininterval=0, bar_format="{n}|{elapsed_s:.0f}|{remaining}"):
        now[0] += 100.0 if k == 0 else 1.0
    states = capsys.readouterr().err.replace("\r", "\n").split()
    assert "0|0|?" in states and "1|0|?" in states, states  # no estimate from the compile's 100 s
    assert not any(s.startswith("1|") and not s.endswith("?") for s in states), states
    # After job 2 of 10: 8 jobs left at 1 s each (counted from the first result), not 8 x 50.5 s.
    assert "2|1|00:08" in states, states
    assert states[-1] == "10|9|00:00"
