"""Model weights that run no code: a ``state_dict`` in ``NAME.pt``, the network rebuilt from the card.

``NAME.pt`` is written by ``torch.save`` and read by ``torch.load(weights_only=True)``, whose
unpickler accepts tensors and plain containers only; the architecture (algorithm, layer widths,
activation, spaces) comes from the validated model card ``NAME.json``, and the weights are checked
against it before anything acts. A legacy SB3 zip unpickles its ``data`` (arbitrary code) and is
read only on an explicit ``allow_pickle=True``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
from gymnasium import spaces

from agents.algos import ALGOS, DEFAULT_QUANTILES, critic_count, critic_outputs, lstm_shape, lstm_size
from agents.card_fields import ACTIVATIONS, CardLike, as_card
from ubvms_gym.io import atomic_save, check_archive, open_regular
from ubvms_gym.tasks import get_task

#: The ``format`` entry of a weights file this version reads.
FORMAT = "ubvms-policy-v1"
#: First layer (a recurrent policy's: its actor LSTM's input weights) and action head of each
#: algorithm's policy (their shapes give the spaces).
LAYERS = {
    name: (f"{a.lstm}.weight_ih_l0" if a.lstm else f"{a.actor[0]}.0.weight", f"{a.actor[1]}.weight")
    for name, a in ALGOS.items()
}
#: The hidden layers of each algorithm's networks: ``(net_arch key, state-dict prefix, output
#: layers after the hidden ones)`` (the critics end in their Q or quantile layer), and SB3's default
#: ``net_arch`` (``agents.algos``).
NETS = {name: a.nets for name, a in ALGOS.items()}
DEFAULT_ARCH = {name: list(a.default_arch) for name, a in ALGOS.items()}
#: The card's activation names and their torch classes (the networks train.py builds and loads).
TORCH_ACTIVATIONS = {
    "tanh": torch.nn.Tanh,
    "relu": torch.nn.ReLU,
    "elu": torch.nn.ELU,
    "leaky_relu": torch.nn.LeakyReLU,
}


def activation_name(fn: Any) -> str:
    """The card's name of an activation class (``torch.nn.Tanh`` -> ``tanh``)."""
    for name, cls in TORCH_ACTIVATIONS.items():
        if fn is cls:
            return name
    raise ValueError(f"activation {fn!r} is not one of {list(ACTIVATIONS)}")


def save_weights(policy: torch.nn.Module, path: str | Path) -> Path:
    """Write ``policy``'s ``state_dict`` to ``path`` (atomically), loadable with ``weights_only=True``."""
    state = {k: v.detach().cpu().clone() for k, v in policy.state_dict().items()}
    return atomic_save(path, lambda tmp: torch.save({"format": FORMAT, "policy": state}, tmp))


def read_weights(path: str | Path) -> dict[str, torch.Tensor]:
    """The ``state_dict`` in ``path`` (read by ``load_torch``); anything but tensors in plain
    containers is refused unrun."""
    data = load_torch(path)
    if not isinstance(data, dict) or data.get("format") != FORMAT or not isinstance(data.get("policy"), dict):
        raise ValueError(f"{path}: not a weights file of format {FORMAT!r}")
    state = data["policy"]
    bad = [k for k, v in state.items() if not isinstance(k, str) or not isinstance(v, torch.Tensor)]
    if bad:
        raise ValueError(f"{path}: policy entries {bad[:3]} are not named tensors")
    check_finite(state, str(path))
    return state


def load_torch(path: str | Path, what: str = "a weights file this project writes") -> Any:
    """``torch.load(weights_only=True)`` of ``path``: a regular file (``ubvms_gym.io.open_regular``)
    whose zip members inflate to at most ``MAX_ARCHIVE_BYTES`` (``check_archive``); else, or if torch
    cannot read it, ValueError naming the file (``what``: the document, for torch's errors)."""
    with open_regular(path) as f:
        check_archive(f, str(path))
        try:
            return torch.load(f, map_location="cpu", weights_only=True)
        except Exception as exc:  # torch raises several kinds; each means "not such a file"
            raise ValueError(f"{path}: not {what} (loaded with weights_only=True): {exc}") from None


def check_finite(state: dict[str, torch.Tensor], where: str) -> None:
    """ValueError naming the tensors of ``state`` that hold NaN or inf (at most three, and a count)."""
    bad = [k for k, v in state.items() if v.is_floating_point() and not bool(torch.isfinite(v).all())]
    if bad:
        more = f" and {len(bad) - 3} more" if len(bad) > 3 else ""
        raise ValueError(f"{where}: weights {', '.join(bad[:3])}{more} hold non-finite values (NaN or inf)")


def _widths(state: dict[str, torch.Tensor], prefix: str) -> list[int]:
    """The output widths of the linear layers ``prefix.K.weight``, in the order of ``K``."""
    layers = {}
    for key, value in state.items():
        index = key.removeprefix(prefix + ".").removesuffix(".weight")
        if key.startswith(prefix + ".") and key.endswith(".weight") and index.isdigit() and value.ndim == 2:
            layers[int(index)] = int(value.shape[0])
    return [layers[k] for k in sorted(layers)]


def check_arch(card: CardLike, state: dict[str, torch.Tensor], where: str) -> None:
    """The card's ``policy_kwargs`` (``net_arch``, ``n_critics``) against the layers of ``state``,
    before any network is built (a card could ask for a network of gigabytes); ValueError naming the key."""
    algo = card["algo"]
    kwargs = card.get("policy_kwargs") or {}
    arch = DEFAULT_ARCH[algo] if kwargs.get("net_arch") is None else kwargs["net_arch"]
    for key, prefix, outputs in NETS[algo]:
        want = list(arch.get(key, []) if isinstance(arch, dict) else arch)
        got = _widths(state, prefix)
        got = got[: len(got) - outputs]
        if want != got:
            raise ValueError(f"{where}: policy_kwargs.net_arch gives the {key} layers {want}, the weights have {got}")
    if ALGOS[algo].off_policy:
        want_critics = kwargs.get("n_critics") or 2
        critics = critic_count(algo, state)
        if critics != want_critics:
            raise ValueError(f"{where}: policy_kwargs.n_critics is {want_critics}, the weights have {critics} critics")
        want_out = (kwargs.get("n_quantiles") or DEFAULT_QUANTILES) if algo == "tqc" else 1
        got_out = critic_outputs(algo, state)
        if got_out != want_out:
            what = "policy_kwargs.n_quantiles is" if algo == "tqc" else "a SAC critic has"
            raise ValueError(f"{where}: {what} {want_out} outputs per critic, the weights have {got_out}")
    _check_lstm(algo, kwargs, state, where)


def _check_lstm(algo: str, kwargs: dict[str, Any], state: dict[str, torch.Tensor], where: str) -> None:
    """A recurrent card's ``lstm_hidden_size`` and ``n_lstm_layers`` against its actor's LSTM."""
    got, want = lstm_shape(algo, state), lstm_size(algo, kwargs)
    if want is not None and got is not None and got != want:  # both None for a feed-forward algo
        raise ValueError(
            f"{where}: policy_kwargs.lstm_hidden_size and n_lstm_layers give an LSTM of {want[0]} units in "
            f"{want[1]} layer(s), the weights have {got[0]} in {got[1]}"
        )


def card_spaces(card: CardLike) -> tuple[int, int]:
    """``(observation dim, action dim)`` the card's action mode, expert and residual options imply.

    A residual's observation is ``agents.residual.ObsLayout``: ``O + A + 3``, plus 3 with
    ``observer_rate``, plus ``history (O + A)``; a plain agent's is the env's O (15 for the station
    task, ``TaskConfig.obs_dim`` for the card's ``task`` "track"). The action is the env's ``A``, 1
    (the heading offset) with ``residual_on`` "heading", 8 with "amplitude_bias".
    """
    from agents.memory import memory_dim, memory_of
    from agents.residual import ObsLayout, policy_action_dim

    card = as_card(card)
    act, obs = card.config.action_dim, card.config.obs_dim
    if not card.get("expert"):
        return memory_dim(memory_of(card), obs, act), act
    opts = card.residual
    return ObsLayout(act, opts["observer_rate"], opts["history"], obs).size, policy_action_dim(opts["residual_on"], act)


def _obs_source(card: CardLike) -> str:
    """What fixes the observation size, for error messages: the expert and any layout option."""
    card = as_card(card)
    text = f"expert {card.get('expert')!r}" if card.get("expert") else f"the {card.task} task"
    extra = [f"{k} {card[k]!r}" for k in ("observer_rate", "history", "memory") if card.get(k)]
    if "lookahead" in get_task(card.task).keywords:  # the look-ahead steps set the observation's size
        given = "lookahead" in card.get("env_kwargs", {})
        extra.append(f"env_kwargs.lookahead {list(card.config.lookahead)}" + ("" if given else " (the default)"))
    return text + (f" with {' and '.join(extra)}" if extra else "")


def _act_source(card: CardLike) -> str:
    """What fixes the action size, for error messages: the action mode, or a residual mode whose
    action is not the env's (``residual_on`` other than "action")."""
    if card.get("expert") and card.get("residual_on") not in (None, "action"):
        return f"residual_on {card.get('residual_on')!r}"
    return f"env_kwargs.action_mode {card.get('env_kwargs', {}).get('action_mode', 'flipper')!r}"


def check_weights(card: CardLike, state: dict[str, torch.Tensor], where: str) -> None:
    """Raise ValueError naming the card key that the weights contradict (algo, spaces, normaliser)."""
    card = as_card(card)
    algo = card["algo"]
    first, head = LAYERS[algo]
    foreign = ALGOS[algo].lstm is None and any(k.startswith("lstm_") for k in state)  # PPO's layers are in it too
    if first not in state or head not in state or foreign:
        kinds = [a for a, keys in LAYERS.items() if set(keys) <= set(state) and a != algo]
        other = " or ".join(kinds) or "unknown"
        raise ValueError(f"{where}: algo is {algo!r} but the weights are of a {other} policy")
    obs_dim, act_dim = card_spaces(card)
    if state[head].shape[0] != act_dim:
        raise ValueError(
            f"{where}: {_act_source(card)} means {act_dim} actions, the weights give {state[head].shape[0]}"
        )
    if state[first].shape[1] != obs_dim:
        raise ValueError(
            f"{where}: {_obs_source(card)} means {obs_dim} observations, the weights take {state[first].shape[1]}"
        )
    check_arch(card, state, where)
    check_norm(card, where)


def check_norm(card: CardLike, where: str) -> None:
    """The card's normaliser must have one mean and one variance per observation entry."""
    card = as_card(card)
    norm = card.get("obs_norm")
    obs_dim = card_spaces(card)[0]
    if norm and not len(norm["mean"]) == len(norm["var"]) == obs_dim:
        raise ValueError(
            f"{where}: obs_norm.mean and obs_norm.var must have {obs_dim} entries (the observation), "
            f"got {len(norm['mean'])} and {len(norm['var'])}"
        )


def build_policy(card: CardLike) -> Any:
    """A fresh SB3 policy of the card's algorithm, architecture and spaces (random weights, CPU)."""
    card = as_card(card)
    obs_dim, act_dim = card_spaces(card)
    arch = dict(card.get("policy_kwargs") or {})
    keys = ("net_arch", "n_critics", "n_quantiles", "lstm_hidden_size", "n_lstm_layers")
    kw: dict[str, Any] = {k: arch[k] for k in keys if arch.get(k) is not None}
    if arch.get("activation_fn"):
        kw["activation_fn"] = TORCH_ACTIVATIONS[arch["activation_fn"]]
    obs_space = spaces.Box(-np.inf, np.inf, (obs_dim,), dtype=np.float32)
    act_space = spaces.Box(-1.0, 1.0, (act_dim,), dtype=np.float32)
    return ALGOS[card["algo"]].policy_cls()(obs_space, act_space, lambda _: 0.0, **kw)


def load_safe_policy(card: CardLike, weights: Path, card_path: Path) -> Any:
    """The card's policy with the weights of ``weights``, checked against the card; eval mode."""
    card = as_card(card)
    state = read_weights(weights)
    check_weights(card, state, f"{card_path}")
    policy = build_policy(card)
    try:
        policy.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        raise ValueError(f"{card_path}: policy_kwargs do not fit the weights in {weights.name}: {exc}") from None
    policy.set_training_mode(False)
    return policy


def check_model_spaces(card: CardLike, model: Any, where: str) -> None:
    """A legacy SB3 model's spaces against the card (the zip path of ``load_policy``)."""
    card = as_card(card)
    obs_dim, act_dim = card_spaces(card)
    if model.action_space.shape != (act_dim,):
        raise ValueError(
            f"{where}: {_act_source(card)} means {act_dim} actions, the model has {model.action_space.shape}"
        )
    if model.observation_space.shape != (obs_dim,):
        raise ValueError(
            f"{where}: {_obs_source(card)} means {obs_dim} observations, the model takes {model.observation_space.shape}"
        )
    check_norm(card, where)
