"""A fresh red-team round, after the first round's fixes: its moderate breaks, and two of its minor ones,
each pinned by a test that failed on the code it probed (8fc1052).

Moderate: a card's normaliser that divides by zero (probe 1), ``docs/make_figures.py`` listing
controllers and scenarios it cannot run (probe 2), a sweep space whose ``n_envs`` range was not
checked at its ends (probe 3). Minor: JSON with a repeated key or a huge integer (probes 8, 9).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PRETRAINED = ROOT / "agents" / "pretrained"


def _run(args: list[str], cwd: Path = ROOT) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, cwd=cwd, timeout=300)


def test_probe_1_a_card_whose_normaliser_divides_by_zero_is_refused_at_load(tmp_path: Path) -> None:
    import agents

    shutil.copyfile(PRETRAINED / "ppo__s0.pt", tmp_path / "m.pt")
    card = json.loads((PRETRAINED / "ppo__s0.json").read_text())
    n = len(card["obs_norm"]["mean"])
    card["obs_norm"].update(mean=[0.0] * n, var=[0.0] * n, eps=0.0)  # 8fc1052: predict gave NaN actions
    (tmp_path / "m.json").write_text(json.dumps(card))
    with pytest.raises(ValueError, match=r"obs_norm var\[0\] \+ eps must be > 0"):
        agents.load_policy(tmp_path / "m.pt")


@pytest.mark.parametrize(
    ("flag", "value", "message"),
    [
        ("--policy", "dobc_arm_ff", "not a station controller"),  # 8fc1052: listed as valid, then a traceback
        ("--scenario", "intervention_test_calm", "not a station scenario"),
    ],
)
def test_probe_2_make_figures_offers_only_what_it_runs(tmp_path: Path, flag: str, value: str, message: str) -> None:
    out = _run(["-m", "ubvms_bench.tools.make_figures", flag, value, "--out", str(tmp_path / "figs")])
    assert out.returncode == 2, out.stderr
    assert f"{flag} {value!r}: {message}" in out.stderr
    assert "Traceback" not in out.stderr and not (tmp_path / "figs").exists()


def test_probe_3_a_sweep_space_beyond_the_n_envs_bound_is_refused_before_any_study(tmp_path: Path) -> None:
    space = tmp_path / "space.yml"
    space.write_text("n_envs: {type: int, low: 1, high: 100000000}\n")
    db = tmp_path / "s.db"
    args = ["-m", "agents.sweep", "--study", "v", "--algo", "ppo", "--space", str(space), "--trials", "1",
            "--timesteps", "64", "--eval-freq", "64", "--storage", f"sqlite:///{db}", "--out", str(tmp_path / "o")]  # fmt: skip
    out = _run(args)
    assert out.returncode == 2, out.stderr
    assert f"{space}: n_envs = 100000000: n_envs must be an integer in [1, 10000]" in out.stderr
    assert not db.exists()  # 8fc1052 made the study and recorded a failed trial first


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('{"algo": "sac", "algo": "ppo"}', "the key 'algo' is given twice"),  # json kept the last silently
        ('{"updates": 1' + "0" * 5000 + "}", "an integer of 5001 digits (at most 100)"),  # Python's own limit, unnamed
    ],
    ids=["repeated_key", "huge_integer"],
)
def test_probe_8_9_json_with_a_repeated_key_or_a_huge_integer_is_refused_naming_the_file(
    tmp_path: Path, text: str, message: str
) -> None:
    from ubvms_gym.io import read_json

    path = tmp_path / "card.json"
    path.write_text(text)
    with pytest.raises(ValueError, match="^" + str(path).replace(".", r"\.") + ": not valid JSON: ") as exc:
        read_json(path)
    assert message in str(exc.value)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--seed", "-1"], "--seed must be an integer in [0, 2**32 - 1], got -1"),  # was SB3's, naming no flag
        (["--seed", str(2**32)], f"--seed must be an integer in [0, 2**32 - 1], got {2**32}"),
        (["--n-envs", "1000000000"], "--n-envs must be at most 10000 (sub-envs per train scenario), got 1000000000"),
    ],
)
def test_probe_4_5_train_names_the_flag_of_a_seed_or_n_envs_out_of_range(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    from ubvms_bench import train

    with pytest.raises(SystemExit) as exc:
        train.parse_args(argv)
    assert exc.value.code == 2
    assert capsys.readouterr().err.strip() == f"train.py: error: {message}"


@pytest.mark.parametrize("name", ["mpc", "dobc_mpc", "pid", "dobc_antsmc"])
def test_probe_6_an_empty_batch_gets_an_empty_action_from_every_baseline(name: str) -> None:
    import gymnasium as gym
    import numpy as np

    import baselines

    ctrl = baselines.make(name, gym.make("UBVMS-Station-v0", action_mode="wrench"))
    action, state = ctrl.predict(np.zeros((0, 15), dtype=np.float32))  # 8fc1052: mpc's reshape error
    assert action.shape == (0, 3)
    assert state is None or state.shape[0] == 0


def test_probe_7_a_state_that_is_not_numbers_is_named() -> None:
    import gymnasium as gym
    import numpy as np

    import baselines

    ctrl = baselines.make("pid", gym.make("UBVMS-Station-v0"))
    with pytest.raises(ValueError, match=r"state must be numbers of shape \(1, 3\), got 'junk'"):
        ctrl.predict(np.zeros(15, dtype=np.float32), state="junk")  # 8fc1052: could not convert string to float


def test_probe_9_a_card_for_another_env_is_refused_naming_the_key(tmp_path: Path) -> None:
    import agents

    shutil.copyfile(PRETRAINED / "ppo__s0.pt", tmp_path / "m.pt")
    card = json.loads((PRETRAINED / "ppo__s0.json").read_text())
    card["env_id"] = "CartPole-v1"  # 8fc1052: loaded and scored as a station agent
    (tmp_path / "m.json").write_text(json.dumps(card))
    with pytest.raises(ValueError, match=r"m\.json: env_id must be a UBVMS-\.\.\.-vN env id, got 'CartPole-v1'"):
        agents.load_policy(tmp_path / "m.pt")
