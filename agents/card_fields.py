"""What some of a card's fields mean, for the card reader (``agents.cards``) and the weights'
loader (``agents.weights``) alike: this module imports nothing of ``agents``, so neither imports
the other to read them."""

from __future__ import annotations

from typing import Any, Literal, get_args

#: Activation names a card (and a hyperparameter file) may give; SB3's defaults: PPO tanh, SAC relu.
Activation = Literal["tanh", "relu", "elu", "leaky_relu"]
ACTIVATIONS: tuple[str, ...] = get_args(Activation)
#: Suites a run may train on (a card's ``train_suite``, ``train.py --suite``); no test suite is one of them.
TrainSuite = Literal["train", "train_wide", "track_train", "intervention_train"]
TRAIN_SUITES: tuple[str, ...] = get_args(TrainSuite)


def residual_options(card: dict[str, Any]) -> dict[str, Any]:
    """A residual card's composition and observation options, with the defaults of an old card
    (``residual_compose`` None for a heading card, where nothing is composed)."""
    on = card.get("residual_on") or "action"
    return {
        "residual_on": on,
        "residual_compose": None if on == "heading" else card.get("residual_compose") or "clip",
        "observer_rate": bool(card.get("observer_rate")),
        "history": int(card.get("history") or 0),
    }


#: The env keywords of a card that fix what the agent's observation and action mean: the action
#: interface, and for the track task the look-ahead steps and the control period (a look-ahead
#: column shows the reference ``lookahead[k] * control_period`` seconds ahead).
CONFIG_KEYS = ("action_mode", "thrust_model", "lookahead", "control_period")


def card_config(card: dict[str, Any]) -> Any:
    """The ``TaskConfig`` of the card's task with the card's ``CONFIG_KEYS`` (the env's defaults where
    absent); ValueError (from ``TaskConfig.build``) naming the bad key or value."""
    from ubvms_gym.sim import TaskConfig

    kw = card.get("env_kwargs", {})
    return TaskConfig.build(task=task_of(card), **{k: kw[k] for k in CONFIG_KEYS if k in kw})


def lookahead_times(config: Any) -> tuple[float, ...]:
    """How far ahead (s) each look-ahead column of ``config``'s track observation shows the reference."""
    return tuple(round(k * config.control_period, 9) for k in config.lookahead)


def task_of(card: dict[str, Any]) -> str:
    """The task (``station``, ``track`` or ``intervention``) an agent's card says it was trained on; cards before the
    track task say none: ``station``."""
    return str(card.get("task", "station"))


def heading_compose_error(compose: str) -> str:
    """Why ``residual_compose`` cannot go with ``residual_on`` "heading": the one message of every
    check (the card, the residual composer, train.py's config)."""
    return (
        f"residual_compose {compose!r} does not apply with residual_on 'heading': the expert's action is sent "
        "unchanged, nothing is composed; leave residual_compose out"
    )
