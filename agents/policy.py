"""Trained agents as ``predict``-style policies over raw env observations.

A shipped agent is ``NAME.zip`` (the SB3 model) beside ``NAME.json`` (its card data: algorithm,
env id, env keywords, residual expert and scale, observation-normalisation statistics, training
command and numbers) and ``NAME.md`` (the human-readable model card).
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3 import PPO, SAC

import baselines
from agents.cards import read_card_file
from agents.residual import ResidualPolicy
from ubvms_gym.sim import TaskConfig
from ubvms_gym.sim.kernel import OBS_DIM

ALGOS = {"ppo": PPO, "sac": SAC}
#: Station-env keywords that define the action interface (the rest is the task, set by scenarios).
INTERFACE_KEYS = ("action_mode", "thrust_model")


class ObsNormalizer:
    """``clip((obs - mean) / sqrt(var + eps), -clip, clip)`` with frozen VecNormalize statistics."""

    def __init__(self, mean: list[float], var: list[float], clip: float, eps: float) -> None:
        self.mean = np.asarray(mean, dtype=np.float64)
        self.std = np.sqrt(np.asarray(var, dtype=np.float64) + eps)
        self.clip = clip

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return np.clip((obs - self.mean) / self.std, -self.clip, self.clip).astype(np.float32)


class _Normalised:
    """Wraps an SB3 model so its ``predict`` takes un-normalised observations."""

    def __init__(self, model: Any, norm: ObsNormalizer | None) -> None:
        self.model = model
        self.norm = norm

    def predict(
        self, obs: np.ndarray, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, Any]:
        x = obs if self.norm is None else self.norm(np.asarray(obs))
        return self.model.predict(x, state=state, episode_start=episode_start, deterministic=deterministic)


class LearnedPolicy:
    """A plain (non-residual) trained model over raw station-env observations."""

    def __init__(self, model: Any, norm: ObsNormalizer | None) -> None:
        self.inner = _Normalised(model, norm)

    def predict(
        self, observation: np.ndarray, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, Any]:
        obs = np.asarray(observation, dtype=np.float32)
        act, _ = self.inner.predict(obs.reshape(-1, OBS_DIM), deterministic=deterministic)
        act = np.asarray(act, dtype=np.float32)
        return (act[0] if obs.ndim == 1 else act), None


def read_card(path: str | Path) -> dict[str, Any]:
    """The JSON card beside a model zip (``NAME.json`` for ``NAME.zip``)."""
    card = Path(path).with_suffix(".json")
    if not card.exists():
        raise ValueError(f"{path}: no model card {card.name} beside it")
    return read_card_file(card)


def load_policy(path: str | Path, env: Any = None) -> Any:
    """Load ``path`` (an SB3 zip with its JSON card) as a ``predict`` policy over raw observations.

    Residual agents come back composed with a fresh instance of their expert; ``env`` (optional)
    supplies the control period and action interface, else the card's keywords do.
    """
    path = Path(path)
    card = read_card(path)  # validated: algo is one of ALGOS
    model = ALGOS[card["algo"]].load(str(path), device="cpu")
    norm = ObsNormalizer(**card["obs_norm"]) if card.get("obs_norm") else None
    wanted = interface(card)
    if env is not None:
        got = baselines.controllers.resolve_config(env)
        for key, value in wanted.items():
            if getattr(got, key) != value:
                raise ValueError(
                    f"{path}: the agent was trained with {key}={value!r}, the env has {key}={getattr(got, key)!r}"
                )
    if card.get("expert"):
        config = baselines.controllers.resolve_config(env) if env is not None else TaskConfig.build(**wanted)
        expert = baselines.make(card["expert"], config)
        return ResidualPolicy(_Normalised(model, norm), expert, float(card["residual_scale"]))
    return LearnedPolicy(model, norm)


def interface(card: dict[str, Any]) -> dict[str, Any]:
    """The station-env keywords an agent must run with (its action interface)."""
    kw = card.get("env_kwargs", {})
    return {k: kw[k] for k in INTERFACE_KEYS if k in kw}


def find_models(folder: str | Path) -> Iterator[tuple[str, Path, dict[str, Any]]]:
    """``(name, zip path, env keywords)`` for every model with a card under ``folder``, sorted.

    A run folder's ``model.zip`` is named after the run folder.
    """
    folder = Path(folder)
    for card in sorted(folder.glob("*.json")):
        zip_path = card.with_suffix(".zip")
        if zip_path.exists():
            name = folder.resolve().name if card.stem == "model" else card.stem
            yield name, zip_path, interface(json.loads(card.read_text()))
