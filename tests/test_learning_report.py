"""``ubvms-learning-report``: every number it writes is one of its sources', or a median or ratio of them
computed here by hand."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from ubvms_bench.tools import learning_report

SCEN = ["test_a", "test_b"]


def _board(folder: Path, scores: dict[str, list[float]], track: dict | None = None) -> None:
    """A results.json with ``pid`` the reference and ``ppo`` (seeds 0, 1) as the learner."""
    episodes = []
    for entrant, rel in scores.items():
        for k, (scenario, seed) in enumerate((s, n) for s in SCEN for n in (0, 1)):
            name = f"{entrant}__s{seed}" if entrant == "ppo" else entrant  # the learner's training seed k: its episodes
            episodes.append({"entrant": name, "scenario": scenario, "seed": seed, "return": -(k + 1.0) / rel[k],
                             "relative_score": rel[k]})  # fmt: skip
    rel_score = {
        "reference": {s: "pid" for s in SCEN},
        "classical": ["pid"],
        "entrants": {
            "pid": {"iqm": 1.0, "ci": [1.0, 1.0], "p_improvement": 0.5, "training_seeds": 1},
            "zero": {"iqm": 0.01, "ci": [0.0, 0.02], "p_improvement": 0.0, "training_seeds": 1},
            "ppo": {"iqm": 0.7, "ci": [0.6, 0.8], "p_improvement": 0.1, "training_seeds": 2},
        },
    }
    folder.mkdir(parents=True)
    (folder / "results.json").write_text(
        json.dumps({"scenarios": SCEN, "episodes": episodes, "relative_score": rel_score, "track": track})
    )


def _cards(models: Path) -> None:
    models.mkdir()
    for seed, minutes in ((0, 3.0), (1, 5.0)):
        card = {"algo": "ppo", "env_kwargs": {"action_mode": "wrench"}, "seed": seed, "timesteps": 1000 + seed,
                "wall_time_s": 60 * minutes, "memory": {"integral": True}}  # fmt: skip
        (models / f"ppo__s{seed}.json").write_text(json.dumps(card))


def test_the_report_holds_its_sources_numbers_and_hand_computed_medians(tmp_path: Path) -> None:
    ones = [1.0] * 4
    _board(tmp_path / "a", {"pid": ones, "zero": [0.01] * 4, "ppo": [0.5, 0.7, 0.9, 0.2]})
    _board(
        tmp_path / "b",
        {"pid": ones, "zero": [0.01] * 4, "ppo": [0.5, 0.7, 0.9, 0.2]},
        learning_report.TRACKS["station, flipper track (flapping)"],
    )
    _cards(tmp_path / "models")
    pid_cost = {(s, n): k + 1.0 for k, (s, n) in enumerate((s, n) for s in SCEN for n in (0, 1))}
    headroom = {
        "episodes": [{"scenario": s, "seed": n, "oracle_cost": c / 2} for (s, n), c in pid_cost.items()],
        "privileged": {
            "episodes": [{"scenario": s, "seed": n, "hold_cost": c * 1.25} for (s, n), c in pid_cost.items()]
        },
    }
    (tmp_path / "h.json").write_text(json.dumps(headroom))
    out = tmp_path / "out"
    assert learning_report.main(["--results", str(tmp_path / "a"), "--flipper-results", str(tmp_path / "b"),
                                 "--headroom", str(tmp_path / "h.json"), "--models", str(tmp_path / "models"),
                                 "--out", str(out)]) == 0  # fmt: skip
    text = (out / "summary.md").read_text()
    # medians per scenario by hand: test_a (0.5, 0.7) -> 0.6, test_b (0.9, 0.2) -> 0.55; minutes 3-5; steps mean 1000.5 -> 1000
    row = "| `ppo` | ppo | plain + error integral | 2 | 1,000 | 3.0-5.0 | 0.700 [0.600, 0.800] | 0.10 | 0.600 | 0.550 |"
    assert text.count(row) == 2
    assert "`pid`" not in text.split("### Head-room")[0].split("|---|")[-1]  # baselines are lines, not rows
    assert "| test_a | 2.000 | 0.800 |" in text and "| test_b | 2.000 | 0.800 |" in text  # c / (c/2), c / 1.25c
    assert (out / "score_vs_wallclock.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_board_without_relative_scores_is_named(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "results.json").write_text(json.dumps({"episodes": []}))
    with pytest.raises(SystemExit) as exc:
        learning_report.main(["--results", str(tmp_path / "a"), "--out", str(tmp_path / "o")])
    assert exc.value.code == 2 and "no relative scores" in capsys.readouterr().err
