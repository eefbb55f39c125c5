"""Trained agents as ``predict``-style policies over raw env observations.

A shipped agent is ``NAME.pt`` (the policy's weights, a ``state_dict`` that runs no code when
loaded) beside ``NAME.json`` (its card: algorithm, architecture, env id, env keywords, residual
expert and scale, observation-normalisation statistics, training command and numbers),
``NAME.md`` (the human-readable model card) and ``NAME.zip`` (the SB3 model, for SB3's own tools;
loading it unpickles code, so it is read only on ``allow_pickle=True``).
"""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

import baselines
from agents.algos import ALGOS
from agents.card_fields import Card, CardLike, as_card, lookahead_times
from agents.cards import load_card, read_card_file
from agents.forward import NumpyActor
from agents.memory import MemoryPolicy, memory_of
from agents.residual import ResidualPolicy
from agents.weights import check_finite, check_model_spaces, load_safe_policy
from baselines.controllers import checked_deterministic, checked_flags, checked_observation
from ubvms_gym.io import check_archive, open_regular
from ubvms_gym.sim import TaskConfig
from ubvms_gym.tasks import get_task

#: Station-env keywords that define the action interface and the observation's extra columns (the
#: rest is the task, set by scenarios).
INTERFACE_KEYS = ("action_mode", "thrust_model", "observe_phase")


class ObsNormalizer:
    """``clip((obs - mean) / sqrt(var + eps), -clip, clip)`` with frozen VecNormalize statistics."""

    def __init__(self, mean: list[float], var: list[float], clip: float, eps: float) -> None:
        self.mean = np.asarray(mean, dtype=np.float64)
        self.std = np.sqrt(np.asarray(var, dtype=np.float64) + eps)
        self.clip = clip

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        # A quotient beyond float64 (a tiny var + eps) is inf, clipped to the card's clip (at most
        # agents.cards.MAX_OBS_CLIP): the float32 result is finite for every finite observation.
        with np.errstate(over="ignore"):
            return np.clip((obs - self.mean) / self.std, -self.clip, self.clip).astype(np.float32)


class PickleWarning(UserWarning):
    """A legacy SB3 zip is being unpickled: it runs whatever code the file holds."""


class _Normalised:
    """Wraps an SB3 model or policy so its ``predict`` takes un-normalised observations.

    Deterministic actions come from ``actor`` (``agents.forward.NumpyActor``, the same network row
    by row), so a row's action does not depend on the batch it is in; sampled ones from SB3.
    """

    def __init__(self, model: Any, norm: ObsNormalizer | None, actor: NumpyActor | None = None) -> None:
        self.model = model
        self.norm = norm
        self.actor = actor

    def predict(
        self, obs: np.ndarray, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, Any]:
        x = obs if self.norm is None else self.norm(np.asarray(obs))
        if deterministic and self.actor is not None:
            return self.actor(np.asarray(x, dtype=np.float32).reshape(-1, self.actor.obs_dim)), state
        return self.model.predict(x, state=state, episode_start=episode_start, deterministic=deterministic)


def _finite32(a: np.ndarray) -> bool:
    """Whether every value of ``a`` is finite once cast to float32, as the LSTM uses it (1e300 is inf)."""
    with np.errstate(over="ignore"):
        return bool(np.isfinite(a.astype(np.float32)).all())


class LearnedPolicy:
    """A plain (non-residual) trained model over raw env observations (station or track).

    A recurrent one (``recurrent_ppo``) follows SB3's recurrent protocol: ``predict`` takes the
    LSTM's ``state`` it returned last (None: zeros, an episode's start) and clears the rows
    ``episode_start`` marks; the state is ``(h, c)``, each (layers, n, units) float32.
    """

    def __init__(self, model: Any, norm: ObsNormalizer | None, actor: NumpyActor | None = None) -> None:
        self.inner = _Normalised(model, norm, actor)
        #: The observation size; ``predict`` refuses another, and non-finite or non-numeric input.
        self.obs_dim = int(np.prod(model.observation_space.shape))
        self.actor = actor

    def predict(
        self, observation: np.ndarray, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, Any]:
        checked_deterministic(deterministic, type(self).__name__)
        obs, single = checked_observation(observation, self.obs_dim)
        start = checked_flags(episode_start, obs.shape[0])
        if self.actor is not None and self.actor.recurrent:
            act, state = self._recurrent(obs, state, start, deterministic)
        else:
            act, state = self.inner.predict(obs.astype(np.float32), deterministic=deterministic)[0], None
        act = np.asarray(act, dtype=np.float32)
        return (act[0] if single else act), state

    def _recurrent(self, obs: np.ndarray, state: Any, start: np.ndarray | None, deterministic: bool) -> tuple[Any, Any]:
        assert self.actor is not None
        n = obs.shape[0]
        zero = self.actor.zero_state(n)
        if state is None:
            state = zero
        elif not (isinstance(state, tuple) and len(state) == 2 and all(
            isinstance(a, np.ndarray) and np.issubdtype(a.dtype, np.floating) and a.shape == zero[0].shape
            and _finite32(a) for a in state
        )):  # fmt: skip
            got = type(state).__name__
            if isinstance(state, tuple):
                got += " of " + ", ".join(
                    f"{getattr(a, 'dtype', type(a).__name__)}{getattr(a, 'shape', '')}" for a in state
                )
            raise ValueError(
                f"state must be the LSTM state predict returned, (h, c) of float arrays {zero[0].shape} finite in float32, "
                f"or None; got {got}"
            )
        keep = np.ones((1, n, 1), dtype=np.float32) if start is None else (~start).astype(np.float32)[None, :, None]
        state = (
            state[0].astype(np.float32) * keep,
            state[1].astype(np.float32) * keep,
        )  # SB3's (1 - episode_start) * state
        x = obs.astype(np.float32)  # as the feed-forward path: the env's float32 observation, normalised
        x = x if self.inner.norm is None else self.inner.norm(x)
        if deterministic:
            return self.actor.step(x, state)
        flags = np.zeros(n, dtype=bool)  # cleared above
        act, new = self.inner.model.predict(x, state, flags, deterministic=False)
        return act, (np.asarray(new[0], dtype=np.float32), np.asarray(new[1], dtype=np.float32))


def read_card(path: str | Path) -> dict[str, Any]:
    """The JSON card beside a model (``NAME.json`` for ``NAME.pt`` or ``NAME.zip``), validated."""
    return _card_beside(path).raw


def _card_beside(path: str | Path) -> Card:
    """``read_card``'s card, read once (``agents.cards.load_card``)."""
    card = Path(path).with_suffix(".json")
    if not card.exists():
        raise ValueError(f"{path}: no model card {card.name} beside it")
    return load_card(card)


def _load_model(path: Path, card: CardLike, allow_pickle: bool) -> Any:
    """The network: ``NAME.pt`` when it exists, else (only with ``allow_pickle``) the SB3 zip."""
    weights, card_path = path.with_suffix(".pt"), path.with_suffix(".json")
    if weights.exists():
        return load_safe_policy(card, weights, card_path)
    legacy = path.with_suffix(".zip")
    if not legacy.exists():
        raise ValueError(f"{path}: no weights file {weights.name} beside the card")
    if not allow_pickle:
        raise ValueError(
            f"{legacy}: a legacy SB3 zip, whose loading unpickles (runs) code from the file, and no "
            f"{weights.name} beside it; convert it (python -m agents.convert) or, for a file you "
            "trust, pass allow_pickle=True (leaderboard.py --allow-pickle)"
        )
    warnings.warn(
        f"{legacy}: loading a legacy SB3 zip unpickles it, which runs any code the file holds; load only files you trust",
        PickleWarning,
        stacklevel=3,
    )
    with open_regular(legacy) as f:  # a named pipe would block SB3's reader
        check_archive(f, str(legacy))
    model = ALGOS[card["algo"]].cls().load(str(legacy), device="cpu")
    check_finite(model.policy.state_dict(), str(legacy))
    check_model_spaces(card, model, str(card_path))
    return model


def renamed(path: Path) -> Path:
    """``path``, or for a model ``NAME`` that is gone where ``NAME__s0`` is (a configuration shipped
    as one model, now as training seeds ``NAME__sK``) its seed 0, with a DeprecationWarning."""
    if any(path.with_suffix(s).exists() for s in (".json", ".pt", ".zip")):
        return path  # NAME itself is there (a missing card is reported as such)
    new = path.with_name(f"{path.stem}__s0{path.suffix}")
    if not new.with_suffix(".json").exists():
        return path
    warnings.warn(
        f"{path.name} is gone: configuration {path.stem!r} ships training seeds {path.stem}__sK; loading "
        f"{new.name}, its seed 0 (retrained, not the old file)",
        DeprecationWarning,
        stacklevel=3,
    )
    return new


def load_policy(path: str | Path, env: Any = None, *, allow_pickle: bool = False) -> Any:
    """Load the agent ``path`` names (``NAME.pt``, ``.zip`` or ``.json``) as a ``predict`` policy.

    The weights come from ``NAME.pt`` (no code runs) and are checked against the card ``NAME.json``
    (algorithm, action and observation spaces, normaliser shape) before anything acts. Without a
    ``.pt``, ``allow_pickle=True`` loads the SB3 zip with a ``PickleWarning``. Residual agents come
    back composed with a fresh instance of their expert, by the card's ``residual_compose`` and
    observation options (``agents.residual``; absent, as in cards written before those options existed: ``"clip"``, no
    ``d_hat_dot``, no history, a residual on the action; ``residual_on`` "heading": the model turns
    the expert's target heading, "amplitude_bias": it moves each flipper's amplitude and bias only);
    ``env`` (optional) supplies the control
    period and action interface, else the card's keywords do. Deterministic actions are computed
    row by row (``agents.forward``), so they do not depend on the batch size.
    """
    path = renamed(Path(path))
    card = _card_beside(path)  # validated: algo is one of ALGOS
    model = _load_model(path, card, allow_pickle)
    norm = ObsNormalizer(**card["obs_norm"]) if card.get("obs_norm") else None
    policy = getattr(model, "policy", model)  # an SB3 model (legacy zip) or its policy (.pt)
    actor = NumpyActor(policy.state_dict(), card["algo"], (card.get("policy_kwargs") or {}).get("activation_fn"))
    wanted = interface(card)
    task = card.task
    if env is not None:
        got = baselines.controllers.resolve_config(env)
        if got.definition != get_task(task):
            raise ValueError(f"{path}: the agent was trained on the {task} task, the env is the {got.task} task")
        for key, value in {"observe_phase": False, **wanted}.items():  # an env with phase columns too
            if getattr(got, key) != value:
                raise ValueError(
                    f"{path}: the agent was trained with {key}={value!r}, the env has {key}={getattr(got, key)!r}"
                )
        if "lookahead" in get_task(task).keywords:  # a look-ahead task: the same look-ahead times
            check_lookahead(path.with_suffix(".json"), card, got)
    config = got if env is not None else card.config
    if card.get("expert"):
        expert = baselines.make(card["expert"], config)
        return ResidualPolicy.from_card(_Normalised(model, norm, actor), expert, card, config)
    memory = memory_of(card)
    if memory.active:
        return MemoryPolicy(LearnedPolicy(model, norm, actor), memory, config)
    return LearnedPolicy(model, norm, actor)


def check_lookahead(card_path: Path, card: CardLike, got: TaskConfig) -> None:
    """A track agent's env shows the reference as far ahead (s) as in training: its look-ahead
    columns' times ``lookahead[k] * control_period`` are the card's ``env_kwargs`` ones (the env's
    defaults where absent); else ValueError naming the card, the key and both values."""
    card = as_card(card)
    trained = card.config
    if lookahead_times(trained) == lookahead_times(got):
        return
    kw = card.get("env_kwargs", {})
    key = "lookahead" if trained.lookahead != got.lookahead else "control_period"
    default = "" if key in kw else " (absent: the env's default)"

    def shown(config: TaskConfig) -> str:
        return (
            f"lookahead={list(config.lookahead)} at control_period={config.control_period} s "
            f"(reference {list(lookahead_times(config))} s ahead, {config.obs_dim} observation columns)"
        )

    raise ValueError(
        f"{card_path}: env_kwargs.{key}: the agent was trained with {shown(trained)}{default}, the env has "
        f"{shown(got)}; its look-ahead columns would mean other times"
    )


def interface(card: CardLike) -> dict[str, Any]:
    """The station-env keywords an agent must run with (its action interface)."""
    kw = card.get("env_kwargs", {})
    return {k: kw[k] for k in INTERFACE_KEYS if k in kw}


def find_models(folder: str | Path) -> Iterator[tuple[str, Path, dict[str, Any]]]:
    """``(name, model path, env keywords)`` for every model with a card under ``folder``, sorted.

    The path is ``NAME.pt`` where it exists, else the legacy ``NAME.zip``; cards are validated
    here (errors name the file and key). A run folder's ``model.*`` is named after the run folder.
    """
    folder = Path(folder)
    for card in sorted(folder.glob("*.json")):
        found = [p for p in (card.with_suffix(".pt"), card.with_suffix(".zip")) if p.exists()]
        if found:
            name = folder.resolve().name if card.stem == "model" else card.stem
            yield name, found[0], interface(read_card_file(card))
