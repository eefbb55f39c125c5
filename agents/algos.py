"""The learning algorithms train.py, the cards and ``load_policy`` know, in one table.

Each entry says where the algorithm's class lives (imported only when used, so reading a card does
not import sb3-contrib), whether it keeps a replay buffer (off-policy: SAC and TQC), whether its
deterministic action is squashed by ``tanh``, and the layout of its policy's ``state_dict``: the
actor's hidden layers and action head, and each network a ``net_arch`` shapes. ``load_policy``
rebuilds the network from the card with this layout and checks the weights against it before
anything acts (``agents.weights``).

- ``ppo``: Stable-Baselines3's PPO (on-policy, a Gaussian clipped to the box).
- ``sac``: Stable-Baselines3's SAC (a tanh-squashed Gaussian, twin Q critics).
- ``tqc``: sb3-contrib's TQC (Truncated Quantile Critics, Kuznetsov et al. 2020): SAC's actor, with
  ``n_critics`` distributional critics of ``n_quantiles`` quantiles each, the top
  ``top_quantiles_to_drop_per_net`` of each dropped from the target (less over-estimation).
- ``recurrent_ppo``: sb3-contrib's RecurrentPPO: PPO whose actor and critic each read the
  observation through an LSTM (``lstm_hidden_size`` units, ``n_lstm_layers`` layers) before their
  MLPs; its memory is the LSTM's state, carried by ``predict``'s ``state`` and cleared by
  ``episode_start`` (SB3's recurrent protocol).
"""

from __future__ import annotations

import importlib
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any, Literal

AlgoName = Literal["ppo", "sac", "tqc", "recurrent_ppo"]


@dataclass(frozen=True)
class Algo:
    """One algorithm: its class, kind and policy layout."""

    name: str
    module: str  # where ``cls_name`` is (``stable_baselines3`` or ``sb3_contrib``)
    cls_name: str
    policy_module: str  # where its MlpPolicy class (``policy_name``) is
    policy_name: str
    off_policy: bool  # a replay buffer (checkpointed as replay_buffer.npz)
    squash: bool  # the deterministic action is tanh(head(latent)), inside (-1, 1)
    actor: tuple[str, str]  # (hidden-layer prefix, action head) of the actor in the state_dict
    nets: tuple[tuple[str, str, int], ...]  # (net_arch key, state-dict prefix, output layers after the hidden ones)
    critic_prefix: str | None  # the critics' state-dict prefix, numbered after it (n_critics)
    default_arch: tuple[int, ...]
    default_activation: str
    sb3_policy: str = "MlpPolicy"  # the policy's name in a hyperparameter entry (SB3's alias)
    lstm: str | None = None  # the actor's LSTM in the state_dict (``recurrent_ppo``), None: feed-forward

    def cls(self) -> Any:
        """The algorithm's class (imports its library)."""
        return getattr(importlib.import_module(self.module), self.cls_name)

    def policy_cls(self) -> Any:
        """Its MlpPolicy class, which ``load_policy`` builds around the card's weights."""
        return getattr(importlib.import_module(self.policy_module), self.policy_name)

    @property
    def net_keys(self) -> tuple[str, str]:
        """The keys a ``net_arch`` mapping must have (``pi`` and ``vf`` or ``qf``)."""
        return self.nets[0][0], self.nets[1][0]


_SAC_ACTOR = ("actor.latent_pi", "actor.mu")
ALGOS: dict[str, Algo] = {
    "ppo": Algo(
        "ppo", "stable_baselines3", "PPO", "stable_baselines3.common.policies", "ActorCriticPolicy",
        off_policy=False, squash=False, actor=("mlp_extractor.policy_net", "action_net"),
        nets=(("pi", "mlp_extractor.policy_net", 0), ("vf", "mlp_extractor.value_net", 0)),
        critic_prefix=None, default_arch=(64, 64), default_activation="tanh",
    ),
    "sac": Algo(
        "sac", "stable_baselines3", "SAC", "stable_baselines3.sac.policies", "SACPolicy",
        off_policy=True, squash=True, actor=_SAC_ACTOR,
        nets=(("pi", "actor.latent_pi", 0), ("qf", "critic.qf0", 1)),
        critic_prefix="critic.qf", default_arch=(256, 256), default_activation="relu",
    ),
    "tqc": Algo(
        "tqc", "sb3_contrib", "TQC", "sb3_contrib.tqc.policies", "TQCPolicy",
        off_policy=True, squash=True, actor=_SAC_ACTOR,
        nets=(("pi", "actor.latent_pi", 0), ("qf", "critic.qf0", 1)),
        critic_prefix="critic.qf", default_arch=(256, 256), default_activation="relu",
    ),
    "recurrent_ppo": Algo(
        "recurrent_ppo", "sb3_contrib", "RecurrentPPO", "sb3_contrib.common.recurrent.policies",
        "RecurrentActorCriticPolicy", off_policy=False, squash=False,
        actor=("mlp_extractor.policy_net", "action_net"),
        nets=(("pi", "mlp_extractor.policy_net", 0), ("vf", "mlp_extractor.value_net", 0)),
        critic_prefix=None, default_arch=(64, 64), default_activation="tanh", sb3_policy="MlpLstmPolicy",
        lstm="lstm_actor",
    ),
}  # fmt: skip
#: Policy keywords only some algorithms take (SB3 would raise a TypeError at construction).
ALGO_POLICY_KEYS = {
    "n_critics": ("sac", "tqc"),
    "n_quantiles": ("tqc",),
    "lstm_hidden_size": ("recurrent_ppo",),
    "n_lstm_layers": ("recurrent_ppo",),
}
#: RecurrentPPO's LSTM when a card or entry does not say (sb3-contrib's defaults): units, layers.
DEFAULT_LSTM = (256, 1)
#: TQC's ``n_quantiles`` when a card or entry does not give it (sb3-contrib's default).
DEFAULT_QUANTILES = 25


def policy_key_error(algo: str, keys: Iterable[str]) -> str | None:
    """Why ``keys`` (the ``policy_kwargs`` given) do not fit ``algo`` (``ALGO_POLICY_KEYS``), or None."""
    given = set(keys)
    for key, algos in ALGO_POLICY_KEYS.items():
        if key in given and algo not in algos:
            return f"policy_kwargs.{key} is a setting of {' and '.join(algos)}, not one of {algo}'s"
    return None


def get_algo(name: str) -> Algo:
    """The table's entry for ``name``; ValueError listing the known ones."""
    if name not in ALGOS:
        raise ValueError(f"unknown algo {name!r}; valid: {list(ALGOS)}")
    return ALGOS[name]


def lstm_size(name: str, policy_kwargs: dict[str, Any] | None) -> tuple[int, int] | None:
    """``(units, layers)`` of the LSTM ``policy_kwargs`` give a recurrent ``name`` (``DEFAULT_LSTM``
    where absent), or None for a feed-forward algorithm."""
    if ALGOS[name].lstm is None:
        return None
    pk = policy_kwargs or {}
    return pk.get("lstm_hidden_size") or DEFAULT_LSTM[0], pk.get("n_lstm_layers") or DEFAULT_LSTM[1]


def lstm_shape(name: str, state: dict[str, Any]) -> tuple[int, int] | None:
    """``(hidden units, layers)`` of the actor's LSTM in an ``name`` policy's ``state_dict``, or None
    for a feed-forward algorithm; (0, 0) where the weights hold no LSTM."""
    prefix = ALGOS[name].lstm
    if prefix is None:
        return None
    layers = sorted(k for k in state if k.startswith(f"{prefix}.weight_hh_l"))
    return (int(state[layers[0]].shape[1]), len(layers)) if layers else (0, 0)


def critic_outputs(name: str, state: dict[str, Any]) -> int | None:
    """The width of the first critic's output layer (1: a Q value; TQC: its ``n_quantiles``), or None for PPO."""
    prefix = ALGOS[name].critic_prefix
    if prefix is None:
        return None
    heads = sorted((int(k.split(".")[2]), k) for k in state if k.startswith(prefix + "0.") and k.endswith(".weight"))
    return int(state[heads[-1][1]].shape[0]) if heads else None


def critic_count(name: str, state: dict[str, Any]) -> int:
    """How many critics the ``state_dict`` of an ``name`` policy holds (0 for PPO)."""
    prefix = ALGOS[name].critic_prefix
    if prefix is None:
        return 0
    rest = [k[len(prefix) :] for k in state if k.startswith(prefix)]
    return len({r.split(".")[0] for r in rest})
