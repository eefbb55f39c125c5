"""The fifth red-team round's agent findings (numbered as in its report), each pinned by a test that
fails on 2fb7ebc, the code it probed (bar those that keep the shipped files valid).

Serious: ``policy_kwargs.net_arch: []`` trained a model its own loader refused (1), and so did
``use_sde: true`` (2). Moderate: a large ``log_std_init`` passed, then training died in torch's NaN
dump (3); ``agents.cards ship`` copied the weights before a card's ``command`` failed to parse,
leaving one run's weights beside another's card (4).
"""

from __future__ import annotations

import json
import re
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from cli_checks import exit_2, never

ROOT = Path(__file__).resolve().parents[1]

import agents  # noqa: E402
from agents import cards, training  # noqa: E402
from agents.algos import ALGOS  # noqa: E402
from ubvms_bench import train  # noqa: E402

PRETRAINED = ROOT / "agents" / "pretrained"
STATION = "UBVMS-Station-v0"
#: The red team's base file: a 64-step PPO (or SAC) run on the station task, in wrench mode.
BASE = {"n_timesteps": 64, "policy": "MlpPolicy", "n_envs": 1, "normalize": {"norm_obs": True, "norm_reward": False},
        "env_kwargs": {"action_mode": "wrench"}, "policy_kwargs": {"net_arch": [4, 4]}}  # fmt: skip
ALGO_KEYS = {"ppo": {"n_steps": 16, "batch_size": 16, "n_epochs": 1},
             "sac": {"learning_starts": 16, "batch_size": 16, "buffer_size": 1000}}  # fmt: skip


def _hp(tmp_path: Path, algo: str, **changes: Any) -> Path:
    """A hyperparameter file of ``BASE`` for ``algo`` with ``changes`` (``policy_kwargs`` merged)."""
    entry = {**BASE, **ALGO_KEYS[algo]}
    pk = {**entry["policy_kwargs"], **changes.pop("policy_kwargs", {})}
    path = tmp_path / "hp.yml"
    path.write_text(json.dumps({STATION: {**entry, **changes, "policy_kwargs": pk}}))  # JSON is YAML
    return path


def _refused_before_any_run(
    tmp_path: Path, algo: str, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], **changes: Any
) -> str:
    """train.py's stderr on ``_hp(...)``: exit 2, no env built, no run folder."""
    hp = _hp(tmp_path, algo, **changes)
    monkeypatch.setattr(training, "make_vec_env", never)
    argv = ["--algo", algo, "--hyperparams", str(hp), "--out", str(tmp_path / "runs"), "--eval-freq", "0",
            "--no-progress"]  # fmt: skip
    err = exit_2(train.main, argv, capsys)
    assert not (tmp_path / "runs").exists()
    return err.replace(str(hp), "HP")


def _card(tmp_path: Path, change: Callable[[dict[str, Any]], None], name: str = "ppo__s0") -> Path:
    """The shipped ``name``'s card, changed by ``change``, at ``tmp_path/m.json``."""
    card = json.loads((PRETRAINED / f"{name}.json").read_text())
    change(card)
    path = tmp_path / "m.json"
    path.write_text(json.dumps(card))
    return path


# ------------------------------------------------------------------------------------------------
# 1: net_arch without hidden layers, or with a network of another algorithm, is refused


@pytest.mark.parametrize(
    ("algo", "net_arch", "message"),
    [
        ("ppo", [], "policy_kwargs: net_arch must be a list of layer widths (1..4096, at most 8) or a mapping"),
        ("sac", [], "policy_kwargs: net_arch must be a list of layer widths"),
        ("ppo", {"pi": [], "vf": []}, "policy_kwargs: net_arch.pi must be a list of 1 to 8 layer widths (1..4096), got []"),
        ("ppo", {"pi": [4], "vf": []}, "policy_kwargs: net_arch.vf must be a list of 1 to 8 layer widths"),
        ("sac", {"pi": [4], "qf": []}, "policy_kwargs: net_arch.qf must be a list of 1 to 8 layer widths"),
        ("ppo", {"pi": [4], "qf": [4]}, "policy_kwargs.net_arch of ppo must map exactly ['pi', 'vf'] to layer lists, "
                                        "got the keys ['pi', 'qf']"),
        ("ppo", {"pi": [4]}, "policy_kwargs.net_arch of ppo must map exactly ['pi', 'vf']"),  # vf: SB3's [] then
        ("sac", {"pi": [4], "vf": [4]}, "policy_kwargs.net_arch of sac must map exactly ['pi', 'qf']"),
    ],
    ids=["ppo_list", "sac_list", "ppo_both_empty", "ppo_vf_empty", "sac_qf_empty", "ppo_qf", "ppo_no_vf", "sac_vf"],
)  # fmt: skip
def test_1_a_net_arch_the_loader_cannot_rebuild_exits_2_naming_the_key_before_any_run(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    algo: str,
    net_arch: Any,
    message: str,
) -> None:
    # 2fb7ebc: each trained (exit 0); [] gave a model.pt its own load_policy refused ("a unknown policy"),
    # a foreign key (ppo's qf) was ignored.
    err = _refused_before_any_run(tmp_path, algo, monkeypatch, capsys, policy_kwargs={"net_arch": net_arch})
    assert f"error: HP: {message}" in err


@pytest.mark.parametrize(
    ("net_arch", "message"),
    [
        ([], "policy_kwargs.net_arch must be a list of layer widths"),
        ({"pi": [64, 64], "vf": []}, "policy_kwargs.net_arch.vf must be a list of 1 to 8 layer widths"),
        ({"pi": [64, 64], "qf": [64, 64]}, "policy_kwargs.net_arch of ppo must map exactly ['pi', 'vf']"),
    ],
    ids=["empty", "empty_vf", "foreign_qf"],
)
def test_1_a_card_with_such_a_net_arch_is_refused_naming_the_file_and_key(
    tmp_path: Path, net_arch: Any, message: str
) -> None:
    path = _card(tmp_path, lambda c: c["policy_kwargs"].update(net_arch=net_arch))
    with pytest.raises(ValueError, match=rf"^{re.escape(str(path))}: ") as exc:
        cards.read_card_file(path)
    assert message in str(exc.value)


def test_1_a_dict_net_arch_of_the_algorithms_networks_trains_and_loads(tmp_path: Path) -> None:
    hp = _hp(tmp_path, "ppo", policy_kwargs={"net_arch": {"pi": [4], "vf": [8, 8]}})
    run = training.train(training.Args(algo="ppo", hyperparams=hp, out=tmp_path / "runs", eval_freq=0, progress=False))
    policy = agents.load_policy(run / "model.pt")
    action, _ = policy.predict([0.0] * 15)
    assert action.shape == (3,)


# ------------------------------------------------------------------------------------------------
# 2: gSDE is refused


@pytest.mark.parametrize(
    ("algo", "changes", "keys"),
    [
        ("ppo", {"use_sde": True}, "['use_sde']"),
        ("sac", {"use_sde": True}, "['use_sde']"),
        ("ppo", {"use_sde": True, "sde_sample_freq": 4}, "['use_sde', 'sde_sample_freq']"),
        ("sac", {"sde_sample_freq": 4}, "['sde_sample_freq']"),
        ("sac", {"use_sde_at_warmup": True}, "['use_sde_at_warmup']"),
    ],
    ids=["ppo", "sac", "ppo_freq", "sac_freq", "sac_warmup"],
)
def test_2_gsde_exits_2_naming_the_key_before_any_run(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    algo: str,
    changes: dict[str, Any],
    keys: str,
) -> None:
    # 2fb7ebc: trained; the model then failed to load (PPO: "size mismatch for log_std"; SAC: "a
    # unknown policy") and its card did not record use_sde.
    err = _refused_before_any_run(tmp_path, algo, monkeypatch, capsys, **changes)
    assert f"error: HP: {algo} hyperparameter(s) {keys} (gSDE exploration, got " in err
    assert "are not supported: a gSDE policy's weights are not loaded" in err


def test_2_use_sde_false_is_sb3s_default_and_passes(tmp_path: Path) -> None:
    hp = _hp(tmp_path, "ppo", use_sde=False)
    assert training.sb3_kwargs("ppo", training.load_hyperparams(hp, STATION), hp)["use_sde"] is False


# ------------------------------------------------------------------------------------------------
# 3: log_std_init is bounded, and a diverged training names its run folder


@pytest.mark.parametrize("value", [50, 90.0, -21, 2.5])
def test_3_a_log_std_init_beyond_the_range_exits_2_naming_the_key(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], value: float
) -> None:
    # 2fb7ebc: 50 and 90 passed; training died in torch's NaN dump, leaving a run folder without a model.
    err = _refused_before_any_run(tmp_path, "ppo", monkeypatch, capsys, policy_kwargs={"log_std_init": value})
    assert (
        f"error: HP: policy_kwargs: log_std_init must be a number in [-20, 2] (SB3's log std bounds), got {value}"
        in err
    )


@pytest.mark.parametrize("value", [-20.0, 2.0])  # cards.LOG_STD_RANGE
def test_3_the_ends_of_the_range_pass(tmp_path: Path, value: float) -> None:
    hp = _hp(tmp_path, "ppo", policy_kwargs={"log_std_init": value})
    kw = training.sb3_kwargs("ppo", training.load_hyperparams(hp, STATION), hp)
    assert kw["policy_kwargs"]["log_std_init"] == value


def test_3_a_card_beyond_the_range_is_refused(tmp_path: Path) -> None:
    path = _card(tmp_path, lambda c: c["policy_kwargs"].update(log_std_init=50.0))
    with pytest.raises(ValueError, match=rf"^{re.escape(str(path))}: policy_kwargs\.log_std_init must be a number in \[-20, 2\]"):  # fmt: skip
        cards.read_card_file(path)


def test_3_a_sweep_space_leaving_the_range_exits_2_before_any_study(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("optuna", reason="the sweep extra is not installed")
    from agents import sweep

    monkeypatch.chdir(tmp_path)  # short paths: a long one is shortened in the message
    Path("space.yml").write_text("policy_kwargs.log_std_init: {type: float, low: -3, high: 60}\n")
    argv = ["--study", "v", "--algo", "ppo", "--space", "space.yml", "--storage", "sqlite:///s.db", "--out", "o",
            "--no-progress"]  # fmt: skip
    err = exit_2(sweep.main, argv, capsys)  # 2fb7ebc: the study began; its trial at 60 died in torch's NaN dump
    assert err.strip().endswith(
        "error: space.yml: policy_kwargs.log_std_init = 60.0: policy_kwargs: log_std_init must be a number in "
        "[-20, 2] (SB3's log std bounds), got 60.0"
    )
    assert not Path("s.db").exists()


def test_3_a_training_whose_distribution_turns_nan_is_named_with_its_run_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import torch
    from stable_baselines3 import PPO

    def nan_learn(self: Any, *args: Any, **kwargs: Any) -> None:
        torch.distributions.Normal(torch.full((16, 3), float("nan")), torch.ones(16, 3))  # torch's own ValueError

    monkeypatch.setattr(PPO, "learn", nan_learn)  # a divergence within the range (a large learning_rate)
    hp = _hp(tmp_path, "ppo")
    out = tmp_path / "runs"
    with pytest.raises(ValueError) as exc:  # 2fb7ebc: torch's message, a 20-line tensor dump naming no key
        training.train(training.Args(algo="ppo", hyperparams=hp, out=out, eval_freq=0, progress=False))
    (run,) = out.iterdir()
    assert str(exc.value) == (
        f"{run}: training diverged at step 0: the policy's action distribution became non-finite (torch: Expected "
        "parameter loc (Tensor of shape (16, 3)) of distribution Normal(loc: torch.Size([16, 3]), scale: "
        "torch.Size([16, 3])) to satisfy the constraint Real(), but found invalid values); likely too large a "
        f"policy_kwargs.log_std_init or learning_rate in {hp}; the run folder keeps its last checkpoint, if any"
    )


# ------------------------------------------------------------------------------------------------
# 4: cards ship checks everything before it writes, and publishes a name's files together


def _run_of(tmp_path: Path, name: str, change: Callable[[dict[str, Any]], None] | None = None) -> Path:
    """A run folder holding the shipped ``name``'s files as ``model.*``, its card changed by ``change``
    and saying seed 0 (these tests ship it as ``ppo__s0``; ship refuses a name of another seed)."""
    run = tmp_path / "run"
    run.mkdir()
    for suffix in (".pt", ".zip", ".json"):
        shutil.copyfile(PRETRAINED / f"{name}{suffix}", run / f"model{suffix}")
    card = {**json.loads((run / "model.json").read_text()), "seed": 0}
    if change is not None:
        change(card)
    (run / "model.json").write_text(json.dumps(card))
    return run


def _shipped(tmp_path: Path) -> tuple[Path, dict[str, bytes]]:
    """A destination folder already holding ``ppo__s0``'s three files, and their bytes."""
    dest = tmp_path / "pretrained"
    dest.mkdir()
    for suffix in (".pt", ".zip", ".json"):
        shutil.copyfile(PRETRAINED / f"ppo__s0{suffix}", dest / f"ppo__s0{suffix}")
    return dest, {p.name: p.read_bytes() for p in dest.iterdir()}


def _unclosed_quote(card: dict[str, Any]) -> None:
    card["command"] += ' "'


def test_4_a_card_whose_command_does_not_parse_is_named_and_nothing_is_written(tmp_path: Path) -> None:
    # 2fb7ebc: shlex's raw "No closing quotation" after ppo__s1's .pt and .zip replaced ppo__s0's,
    # beside ppo__s0's card: load_policy loaded the mix silently.
    run, (dest, before) = _run_of(tmp_path, "ppo__s1", _unclosed_quote), _shipped(tmp_path)
    with pytest.raises(
        ValueError,
        match=rf"^{re.escape(str(run / 'model.json'))}: command '.*' is no command line: No closing quotation$",
    ):
        cards.ship(run, "ppo__s0", best=False, dest=dest)
    assert {p.name: p.read_bytes() for p in dest.iterdir()} == before


def test_4_weights_that_contradict_the_card_are_refused_before_anything_is_written(tmp_path: Path) -> None:
    run, (dest, before) = _run_of(tmp_path, "ppo__s1"), _shipped(tmp_path)
    shutil.copyfile(PRETRAINED / "sac__s0.pt", run / "model.pt")  # 2fb7ebc: shipped as a PPO card's weights
    with pytest.raises(ValueError, match=rf"^{re.escape(str(run / 'model.json'))}: algo is 'ppo' but the weights are of a sac"):  # fmt: skip
        cards.ship(run, "ppo__s0", best=False, dest=dest)
    assert {p.name: p.read_bytes() for p in dest.iterdir()} == before


def test_4_a_failed_copy_leaves_the_destination_as_it_was(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    run, (dest, before) = _run_of(tmp_path, "ppo__s1"), _shipped(tmp_path)
    copy = shutil.copyfile

    def copy_but_the_zip(src: Any, dst: Any) -> Any:
        if str(src).endswith(".zip"):
            raise OSError(28, "No space left on device")
        return copy(src, dst)

    monkeypatch.setattr(shutil, "copyfile", copy_but_the_zip)
    with pytest.raises(OSError, match="No space left"):  # 2fb7ebc: the new .pt was already in place
        cards.ship(run, "ppo__s0", best=False, dest=dest, replace=True)
    assert {p.name: p.read_bytes() for p in dest.iterdir()} == before  # no temporaries left either
    monkeypatch.undo()
    assert cards.ship(run, "ppo__s0", best=False, dest=dest, replace=True) == dest / "ppo__s0.pt"
    assert (dest / "ppo__s0.pt").read_bytes() == (PRETRAINED / "ppo__s1.pt").read_bytes()
    assert json.loads((dest / "ppo__s0.json").read_text())["run"] == "run"
    assert sorted(p.name for p in dest.iterdir()) == ["ppo__s0.json", "ppo__s0.pt", "ppo__s0.zip"]


def test_4_cards_ship_exits_2_naming_the_card_and_key(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    run, (dest, before) = _run_of(tmp_path, "ppo__s1", _unclosed_quote), _shipped(tmp_path)
    monkeypatch.setattr(cards, "PRETRAINED", dest)  # never agents/pretrained itself,
    monkeypatch.setattr(cards.ship, "__defaults__", (dest,))  # nor with 2fb7ebc's default bound at definition
    err = exit_2(cards.main, ["ship", str(run), "ppo__s0"], capsys)
    assert f"error: {run / 'model.json'}: command " in err and "is no command line: No closing quotation" in err
    assert {p.name: p.read_bytes() for p in dest.iterdir()} == before


# ------------------------------------------------------------------------------------------------
# The shipped files stay valid under the new bounds


def test_every_shipped_card_and_search_space_stays_valid() -> None:
    found = sorted(PRETRAINED.glob("*.json"))
    assert found
    for path in found:
        cards.read_card_file(path)
    pytest.importorskip("optuna", reason="the sweep extra is not installed")
    from agents import sweep

    for space_file in sorted((training.HYPERPARAMS / "search").glob("*.yml")):
        algo = next(a for a in sorted(ALGOS, key=len, reverse=True) if space_file.stem.startswith(a))
        residual = "residual" in space_file.stem
        env_id = training.ENV_IDS[("station", residual)]
        base_file = training.HYPERPARAMS / f"{space_file.stem}.yml"  # its own base (ppo_residual_mpc), else algo's
        base_file = base_file if base_file.exists() else training.HYPERPARAMS / f"{algo}.yml"
        base = training.load_hyperparams(base_file, env_id)
        sweep.check_space(sweep.load_space(space_file, algo, env_id), base, algo, env_id, space_file)
