"""The leaderboard's tracks: ``--action-mode`` / ``--thrust-model`` for every entrant.

The flipper track under ``flapping`` is checked end to end on one scenario against hand values: a
learned entrant sending zeros in the 16-dim flipper space flaps at half amplitude and half frequency
with zero bias, so it makes no thrust and costs a cycle-mean power of ``4 k_P (2 pi f A)^3 4 / (3 pi)``
over the episode's whole cycles (docs/env.md, "The flapping model"); the ``zero`` baseline asks for
a zero wrench, which the flapping inversion makes with zero amplitude: no power at all.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
from ubvms_bench import leaderboard  # noqa: E402
from ubvms_gym.eval.metrics import FLAPPING_METRICS, METRICS  # noqa: E402
from ubvms_gym.sim.params import NOMINAL_FLIPPERS as FL  # noqa: E402

WRENCH_REASON = "trained with action_mode='wrench', thrust_model='fal'; the track runs action_mode='flipper', thrust_model='flapping'"


def _learned(name: str, env_kwargs: dict) -> leaderboard.Entrant:
    """A learned entrant that always sends zeros (its loader needs no file)."""

    def make(env: object) -> object:
        return None if env is None else (lambda obs: np.zeros((len(obs), 16)))

    return leaderboard.Entrant(name, make, env_kwargs, source=f"models/{name}.pt")


def test_track_keywords_metrics_and_folders() -> None:
    default = leaderboard.Interface()
    assert default.default and default.env_kwargs() == {} and default.name == "default"
    assert default.out == ROOT / "results"
    assert default.metrics() == METRICS and default.headline() == leaderboard.HEADLINE
    flap = leaderboard.Interface(thrust_model="flapping")  # the action mode defaults to the env's
    assert flap.env_kwargs() == {"action_mode": "flipper", "thrust_model": "flapping"}
    assert flap.name == "flipper_flapping" and flap.out == ROOT / "results_flipper_flapping"
    names = list(METRICS)
    at = names.index("flapping_energy") + 1
    assert list(flap.metrics()) == [*names[:at], *FLAPPING_METRICS, *names[at:]]
    assert flap.headline()[-1] == "flapping_energy"
    wrench = leaderboard.Interface(action_mode="wrench")
    assert wrench.env_kwargs() == {"action_mode": "wrench", "thrust_model": "fal"}
    assert wrench.metrics() == METRICS


def test_track_is_the_deprecated_old_name_of_interface() -> None:
    with pytest.warns(DeprecationWarning, match=r"leaderboard\.Track is renamed Interface"):
        old = leaderboard.Track
    assert old is leaderboard.Interface
    with pytest.warns(DeprecationWarning):
        assert leaderboard.Track(thrust_model="flapping") == leaderboard.Interface(thrust_model="flapping")
    with pytest.raises(AttributeError, match="no attribute 'Tracks'"):
        leaderboard.Tracks  # noqa: B018


def test_on_track_gives_baselines_the_track_and_skips_or_refuses_other_interfaces() -> None:
    entrants = [
        *leaderboard.baseline_entrants(["pid", "zero"]),
        _learned("w", {"action_mode": "wrench"}),
        _learned("f", {"action_mode": "flipper", "thrust_model": "flapping"}),
        _learned("plain", {}),  # the env's defaults: flipper mode under fal
    ]
    track = leaderboard.Interface("flipper", "flapping")
    kept, skipped = leaderboard.on_track(entrants, track)
    assert [e.name for e in kept] == ["pid", "zero", "f"]
    assert all(e.env_kwargs == {"action_mode": "flipper", "thrust_model": "flapping"} for e in kept)
    assert skipped == {
        "w": WRENCH_REASON,
        "plain": "trained with action_mode='flipper', thrust_model='fal'; the track runs action_mode='flipper', "
        "thrust_model='flapping'",
    }
    with pytest.raises(ValueError, match="entrant 'w' cannot run on the flipper_flapping track: trained with"):
        leaderboard.on_track(entrants, track, named=["pid", "w"])
    # The default track leaves every entrant of the default thrust model as it was, and sends the
    # agent trained under flapping to its own track: its physics differ from the baselines' there.
    same, other = leaderboard.on_track(entrants, leaderboard.DEFAULT_TRACK)
    assert same == [e for e in entrants if e.name != "f"]
    assert other == {
        "f": "trained with thrust_model='flapping'; the default track runs the baselines under 'fal': it runs "
        "on the flipper_flapping track (--action-mode flipper --thrust-model flapping)"
    }
    with pytest.raises(ValueError, match="entrant 'f' cannot run on the default track: trained with thrust_model"):
        leaderboard.on_track(entrants, leaderboard.DEFAULT_TRACK, named=["f"])


def _patch_entrants(monkeypatch: pytest.MonkeyPatch) -> None:
    base = leaderboard.baseline_entrants
    monkeypatch.setattr(leaderboard, "baseline_entrants", lambda names=None, task=None: base(["pid", "zero"]))
    found = [_learned("w", {"action_mode": "wrench"}), _learned("f", {"thrust_model": "flapping"})]
    monkeypatch.setattr(leaderboard, "agent_entrants", lambda models, allow_pickle=False: found)


def test_flipper_track_scores_flapping_energy_and_power_and_lists_the_skipped(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    _patch_entrants(monkeypatch)
    out = tmp_path / "track"
    argv = ["--action-mode", "flipper", "--thrust-model", "flapping", "--scenarios", "paper_s1", "--seeds", "2"]
    assert leaderboard.main([*argv, "--out", str(out), "--no-progress", "--verbose"]) == 0
    err = capsys.readouterr().err
    assert f"leaderboard: skipping w on the flipper_flapping track: {WRENCH_REASON}" in err
    rows = list(csv.DictReader((out / "results.csv").open()))
    assert {r["entrant"] for r in rows} == {"pid", "zero", "f"}
    by = {(r["entrant"], int(r["seed"])): r for r in rows}
    # f's zeros: A = amp_max / 2, f = freq_max / 2 (1 Hz), theta = 0; paper_s1 lasts 12 s, 12 cycles.
    amp, freq, seconds = FL.amp_max / 2, FL.freq_max / 2, 12.0
    power = 4 * FL.thrust_coefficient * FL.r_cp * (2 * math.pi * freq * amp) ** 3 * 4 / (3 * math.pi)
    for seed in (0, 1):
        # rel 1e-5: the CSV's values are quantised to 6 significant digits (ubvms_gym.eval.rounding)
        assert float(by[("f", seed)]["flapping_power"]) == pytest.approx(power, rel=1e-5)
        assert float(by[("f", seed)]["flapping_energy"]) == pytest.approx(power * seconds, rel=1e-5)
        assert float(by[("zero", seed)]["flapping_energy"]) == 0.0
        pid = by[("pid", seed)]
        assert float(pid["flapping_energy"]) > 0.0
        assert float(pid["flapping_energy"]) == pytest.approx(float(pid["flapping_power"]) * seconds, rel=1e-5)
    md = (out / "LEADERBOARD.md").read_text()
    assert "track `flipper_flapping`" in md and "flapping_power (W, ↓)" in md and "flapping_energy (J, ↓)" in md
    assert f"- `w`: {WRENCH_REASON}" in md
    data = json.loads((out / "results.json").read_text())
    assert data["track"] == {"action_mode": "flipper", "thrust_model": "flapping"}
    assert data["skipped"] == {"w": WRENCH_REASON}
    assert (out / "bar_flapping_energy.png").is_file()


def test_a_named_entrant_of_another_interface_is_refused_with_exit_2(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    _patch_entrants(monkeypatch)
    monkeypatch.setattr(leaderboard, "score", lambda *a, **k: pytest.fail("scored before the check"))
    out = tmp_path / "lb"
    with pytest.raises(SystemExit) as exc:
        leaderboard.main(["--thrust-model", "flapping", "--entrants", "pid", "w", "--out", str(out), "--no-progress"])
    assert exc.value.code == 2
    assert f"entrant 'w' cannot run on the flipper_flapping track: {WRENCH_REASON}" in capsys.readouterr().err
    assert not out.exists()


def test_a_bad_track_option_exits_2_naming_the_choices(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        leaderboard.main(["--thrust-model", "flap"])
    assert exc.value.code == 2
    assert "argument --thrust-model: invalid choice: 'flap' (choose from" in capsys.readouterr().err
