"""The red team's hostile inputs (cases numbered as in its report): hostile cards, weights and ``predict`` input, each named.

Cases 1, 2, 20, 21 and 22. Each test here fails on d9211a5 (the branch point of this fix): a card
that builds a network of gigabytes before refusing, NaN weights that load, NaN actions or raw
numpy errors from ``predict``, errors that name no card, flags coerced from strings and numbers.
Bar three that pin behaviour kept: a residual's expert refused a NaN observation already, a good
observation and boolean flags are taken.
"""

from __future__ import annotations

import json
import math
import re
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

import agents
import baselines
from agents.cards import MAX_LAYERS
from ubvms_gym.sim import TaskConfig

ROOT = Path(__file__).resolve().parents[1]
PRETRAINED = ROOT / "agents" / "pretrained"


def _model(tmp_path: Path, name: str, edit: Any = None) -> Path:
    """The shipped model ``name`` copied to ``tmp_path/m.*``, its card edited by ``edit``."""
    shutil.copyfile(PRETRAINED / f"{name}.pt", tmp_path / "m.pt")
    card = json.loads((PRETRAINED / f"{name}.json").read_text())
    if edit is not None:
        edit(card)
    (tmp_path / "m.json").write_text(json.dumps(card))
    return tmp_path / "m.pt"


def _leaderboard() -> Any:
    from ubvms_bench import leaderboard

    return leaderboard


# ------------------------------------------------------------------------------------------------
# 1 and 2: a card's architecture and the weights are checked before anything is built


def test_1_a_card_asking_for_a_huge_network_is_refused_before_it_is_built(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # d9211a5: [4096] * 6 beside the 64x64 weights built 1.2 GB of network (89 s), then refused.
    from agents import weights

    def built(card: dict[str, Any]) -> None:
        raise AssertionError("the network was built before the card was checked against the weights")

    monkeypatch.setattr(weights, "build_policy", built)
    path = _model(tmp_path, "ppo__s0", lambda c: c["policy_kwargs"].update(net_arch=[4096] * 6))
    with pytest.raises(ValueError, match=r"m\.json: policy_kwargs\.net_arch gives the pi layers \[4096, 4096, 4096, 4096, 4096, 4096\], the weights have \[64, 64\]$"):  # fmt: skip
        agents.load_policy(path)


@pytest.mark.parametrize(
    "name,arch,message",
    [
        ("ppo__s0", {"pi": [64, 64], "vf": [64]}, r"gives the vf layers \[64\], the weights have \[64, 64\]"),
        ("sac__s0", {"pi": [256, 256], "qf": [256, 256]}, r"gives the pi layers \[256, 256\], the weights have \[128, 128\]"),
    ],
    ids=["ppo-value-net", "sac-actor"],
)  # fmt: skip
def test_1_every_network_of_the_card_is_checked_against_the_weights(
    tmp_path: Path, name: str, arch: dict[str, list[int]], message: str
) -> None:
    card = json.loads((PRETRAINED / f"{name}.json").read_text())
    assert card["policy_kwargs"].get("net_arch") != arch
    path = _model(tmp_path, name, lambda c: c["policy_kwargs"].update(net_arch=arch))
    with pytest.raises(ValueError, match=r"m\.json: policy_kwargs\.net_arch " + message):
        agents.load_policy(path)


def test_1_a_sac_card_with_another_number_of_critics_is_refused(tmp_path: Path) -> None:
    path = _model(tmp_path, "sac__s0", lambda c: c["policy_kwargs"].update(n_critics=5))
    with pytest.raises(ValueError, match=r"m\.json: policy_kwargs\.n_critics is 5, the weights have 2 critics$"):
        agents.load_policy(path)


def test_1_the_layer_list_is_bounded(tmp_path: Path) -> None:
    path = _model(tmp_path, "ppo__s0", lambda c: c["policy_kwargs"].update(net_arch=[64] * (MAX_LAYERS + 1)))
    with pytest.raises(
        ValueError, match=rf"net_arch must be a list of layer widths \(1\.\.4096, at most {MAX_LAYERS}\)"
    ):
        agents.load_policy(path)


def _nan_weights(path: Path, key: str | None = None) -> None:
    data = torch.load(path, map_location="cpu", weights_only=True)
    for k, v in data["policy"].items():
        if key is None or k == key:
            v.fill_(math.nan)
    torch.save(data, path)


def test_2_nan_weights_are_refused_at_load_naming_the_file(tmp_path: Path) -> None:
    # d9211a5: loaded; predict returned NaN and the leaderboard died mid-scoring naming no entrant.
    path = _model(tmp_path, "ppo__s0")
    _nan_weights(path, "action_net.bias")
    with pytest.raises(ValueError, match=rf"^{path}: weights action_net\.bias hold non-finite values \(NaN or inf\)$"):
        agents.load_policy(path)
    _nan_weights(path)
    with pytest.raises(ValueError, match=r"m\.pt: weights log_std, mlp_extractor\.policy_net\.0\.weight, mlp_extractor\.policy_net\.0\.bias and 10 more hold"):  # fmt: skip
        agents.load_policy(path)


def test_2_nan_weights_of_a_residual_are_refused_and_the_leaderboard_names_them_before_scoring(tmp_path: Path) -> None:
    path = _model(tmp_path, "ppo_residual__s0")
    _nan_weights(path, "action_net.weight")
    lb = _leaderboard()
    with pytest.raises(ValueError, match=rf"^{path}: weights action_net\.weight hold non-finite values"):
        lb.load_entrants(lb.agent_entrants(tmp_path))


# ------------------------------------------------------------------------------------------------
# 21: a card's bad action mode or expert names the card


@pytest.mark.parametrize(
    "name,edit,message",
    [
        ("ppo__s0", lambda c: c["env_kwargs"].update(action_mode="bogus"),
         r"env_kwargs: unknown action_mode 'bogus'; valid: \['flipper', 'wrench'\]"),
        ("ppo_residual__s0", lambda c: c.update(expert="nope"),
         r"expert 'nope': unknown baseline for the station task; valid: \['dobc_antsmc',"),
    ],
    ids=["action-mode", "expert"],
)  # fmt: skip
def test_21_a_card_with_a_bogus_action_mode_or_expert_is_named_by_load_policy_and_the_leaderboard(
    tmp_path: Path, name: str, edit: Any, message: str
) -> None:
    # d9211a5: "unknown action_mode 'bogus'" and "unknown controller 'nope'", naming no file.
    path = _model(tmp_path, name, edit)
    card = re.escape(str(tmp_path / "m.json"))
    with pytest.raises(ValueError, match=rf"^{card}: {message}"):
        agents.load_policy(path)
    with pytest.raises(ValueError, match=rf"^{card}: {message}"):
        _leaderboard().agent_entrants(tmp_path)


# ------------------------------------------------------------------------------------------------
# 20 and 22: predict's input


@pytest.mark.parametrize("name", ["ppo__s0", "sac__s0", "ppo_residual__s0"])
@pytest.mark.parametrize(
    "obs,message",
    [
        (np.full(15, np.nan), r"observation must be finite and within float32 \(\|x\| <= 3\.403e\+38\); row\(s\) \[0\] are not"),
        (None, r"observation must be numbers, got dtype object"),
        (np.zeros(14), r"observation must have shape \(15,\) or \(n, 15\), got \(14,\)"),
        (np.zeros((2, 16)), r"observation must have shape \(15,\) or \(n, 15\), got \(2, 16\)"),
    ],
    ids=["nan", "none", "short", "wide-batch"],
)  # fmt: skip
def test_20_a_learned_policy_names_a_nan_none_or_misshapen_observation(name: str, obs: Any, message: str) -> None:
    # d9211a5: a NaN action, IndexError, and numpy's "cannot reshape".
    policy = agents.load_policy(PRETRAINED / f"{name}.pt")
    with pytest.raises(ValueError, match="^" + message):
        policy.predict(obs)


def test_20_a_learned_policy_still_acts_on_a_good_observation_and_a_batch() -> None:
    policy = agents.load_policy(PRETRAINED / "ppo__s0.pt")
    one, _ = policy.predict(np.zeros(15, dtype=np.float32))
    batch, _ = policy.predict(np.zeros((3, 15)))
    assert one.shape == (3,) and batch.shape == (3, 3) and np.isfinite(batch).all()
    assert np.array_equal(batch[1], one)


@pytest.mark.parametrize("flags", ["yes", [0.5], [1], np.array([None])], ids=["string", "float", "int", "object"])
@pytest.mark.parametrize("who", ["pid", "dobc_antsmc", "ppo__s0", "ppo_residual__s0"])
def test_22_episode_start_that_is_not_booleans_is_named(who: str, flags: Any) -> None:
    # d9211a5: "yes" and [0.5] were coerced to True.
    if who in baselines.available():
        policy = baselines.make(who, TaskConfig.build(action_mode="wrench"))
    else:
        policy = agents.load_policy(PRETRAINED / f"{who}.pt")
    with pytest.raises(ValueError, match=r"^episode_start must be booleans \(True or False, one per row\), got dtype "):
        policy.predict(np.zeros(15), episode_start=flags)


def test_22_boolean_episode_start_is_taken() -> None:
    ctrl = baselines.make("pid", TaskConfig.build(action_mode="wrench"))
    for flags in (True, np.bool_(False), [True], np.array([False, True])):
        obs = np.zeros((np.size(flags), 15))
        action, _ = ctrl.predict(obs, episode_start=flags)
        assert np.shape(action) == (np.size(flags), 3)
