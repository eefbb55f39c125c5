"""The ninth red-team round's leaderboard breaks: the same weights saved again counted as a second
training seed, and ``--out results`` given by hand let a partial run replace the full leaderboard."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from cli_checks import exit_2, never

from ubvms_bench import leaderboard

ROOT = Path(__file__).resolve().parents[1]
PRETRAINED = ROOT / "agents" / "pretrained"
SCEN = "test_s1_3dof"


def _resaved(folder: Path, name: str, seed: int, source: str = "ppo__s0") -> None:
    """``folder/name.{pt,json}``: ``source``'s weights loaded and saved again (other bytes, the same
    tensors), its card saying ``seed``."""
    folder.mkdir(parents=True, exist_ok=True)
    torch.save(torch.load(PRETRAINED / f"{source}.pt", weights_only=True), folder / f"{name}.pt")
    card = {**json.loads((PRETRAINED / f"{source}.json").read_text()), "seed": seed}
    (folder / f"{name}.json").write_text(json.dumps(card))


def test_the_same_weights_saved_again_are_identical_weights(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """Two ``torch.save`` of one model differ in bytes: ranked as '(2 seeds)' before."""
    monkeypatch.setattr(leaderboard, "score", never)
    m = tmp_path / "m"
    _resaved(m, "foo__s1", 1)
    _resaved(m, "foo__s2", 2)
    assert (m / "foo__s1.pt").read_bytes() != (m / "foo__s2.pt").read_bytes()
    assert leaderboard.weights_digest(m / "foo__s1.pt") == leaderboard.weights_digest(m / "foo__s2.pt")
    argv = ["--models", str(m), "--seeds", "2", "--scenarios", SCEN, "--out", str(tmp_path / "lb")]
    err = exit_2(leaderboard.main, [*argv, "--entrants", "foo__s1", "foo__s2", "pid"], capsys)
    assert f"{m / 'foo__s1.pt'} and {m / 'foo__s2.pt'}: identical weights under training seeds 1 and 2" in err
    # Two training runs differ in their tensors.
    assert leaderboard.weights_digest(PRETRAINED / "ppo__s0.pt") != leaderboard.weights_digest(
        PRETRAINED / "ppo__s1.pt"
    )


@pytest.mark.parametrize("out", ["results", str(ROOT / "results"), str(ROOT / "results" / ".." / "results")])
def test_a_partial_run_into_the_default_folder_given_by_hand_is_refused(
    out: str, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """``--out results --seeds 1 --scenarios test_s1_3dof --entrants pid`` replaced the full set."""
    monkeypatch.chdir(ROOT)
    monkeypatch.setattr(leaderboard, "score", never)
    before = (ROOT / "results" / "results.json").read_bytes()
    argv = ["--out", out, "--seeds", "1", "--scenarios", SCEN, "--entrants", "pid"]
    err = exit_2(leaderboard.main, argv, capsys)
    assert f"a partial run would replace the full leaderboard in its default folder {out}; give another --out" in err
    assert (ROOT / "results" / "results.json").read_bytes() == before


def test_another_leaderboards_default_folder_is_refused(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(leaderboard, "score", never)
    out = ROOT / "results_track"
    err = exit_2(leaderboard.main, ["--out", str(out)], capsys)
    assert (
        f"--out {out}: the default folder of the track task's default leaderboard, not this station task's "
        "default one; give another --out"
    ) in err
