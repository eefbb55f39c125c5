"""What some of a card's fields mean, for the card reader (``agents.cards``) and the weights'
loader (``agents.weights``) alike: this module imports nothing of ``agents``, so neither imports
the other to read them."""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING, Any, Literal, get_args

if TYPE_CHECKING:
    from ubvms_gym.sim import TaskConfig
    from ubvms_gym.validation import Model

#: Activation names a card (and a hyperparameter file) may give; SB3's defaults: PPO tanh, SAC relu.
Activation = Literal["tanh", "relu", "elu", "leaky_relu"]
ACTIVATIONS: tuple[str, ...] = get_args(Activation)
#: Suites a run may train on (a card's ``train_suite``, ``train.py --suite``); no test suite is one of them.
TrainSuite = Literal["train", "train_wide", "track_train", "intervention_train"]
TRAIN_SUITES: tuple[str, ...] = get_args(TrainSuite)


@dataclass(frozen=True, eq=False)
class Card(Mapping[str, Any]):
    """A model card, read once: its mapping as written (``raw``; the card reads as it, ``card["algo"]``),
    the validated ``ModelCard`` (``model``; None for a card given as a plain mapping, which is taken as
    it is), and what the loaders derive from it, each built once: the ``task``, the ``TaskConfig``
    (``config``, ``card_config``) and a residual's options (``residual``, ``residual_options``).

    ``agents.cards.load_card`` builds one from a file; the functions that take a card take a ``Card``
    or a plain mapping (``as_card`` at the door). Equal to a mapping of the same entries.
    """

    raw: dict[str, Any]
    model: Model | None = None  # agents.cards.ModelCard (not imported: agents.cards imports this module)

    def __getitem__(self, key: str) -> Any:
        return self.raw[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self.raw)

    def __len__(self) -> int:
        return len(self.raw)

    @cached_property
    def task(self) -> str:
        """The task (``station``, ``track`` or ``intervention``) the agent was trained on; none given: ``station``."""
        return str(self.raw.get("task", "station"))

    @cached_property
    def config(self) -> TaskConfig:
        """The ``TaskConfig`` of the card's task with the card's ``CONFIG_KEYS`` (the env's defaults where
        absent); ValueError (from ``TaskConfig.build``) naming the bad key or value."""
        from ubvms_gym.sim import TaskConfig

        kw = self.raw.get("env_kwargs", {})
        return TaskConfig.build(task=self.task, **{k: kw[k] for k in CONFIG_KEYS if k in kw})

    @cached_property
    def residual(self) -> dict[str, Any]:
        """A residual card's composition and observation options, with the defaults of an old card
        (``residual_compose`` None for a heading card, where nothing is composed)."""
        on = self.raw.get("residual_on") or "action"
        return {
            "residual_on": on,
            "residual_compose": None if on == "heading" else self.raw.get("residual_compose") or "clip",
            "observer_rate": bool(self.raw.get("observer_rate")),
            "history": int(self.raw.get("history") or 0),
        }


#: A model card: a ``Card`` (``agents.cards.load_card``) or a plain mapping of one.
CardLike = Card | Mapping[str, Any]


def as_card(card: CardLike) -> Card:
    """``card`` as a ``Card``: itself, or a plain mapping (taken as it is, not validated) wrapped."""
    if isinstance(card, Card):
        return card
    return Card(card if isinstance(card, dict) else dict(card))


def residual_options(card: CardLike) -> dict[str, Any]:
    """A residual card's composition and observation options, with the defaults of an old card
    (``residual_compose`` None for a heading card, where nothing is composed): ``Card.residual``."""
    return dict(as_card(card).residual)


#: The env keywords of a card that fix what the agent's observation and action mean: the action
#: interface, the fin-phase columns (``observe_phase``), and for the track task the look-ahead steps
#: and the control period (a look-ahead column shows the reference ``lookahead[k] * control_period``
#: seconds ahead).
CONFIG_KEYS = ("action_mode", "thrust_model", "observe_phase", "lookahead", "control_period")


def card_config(card: CardLike) -> TaskConfig:
    """The ``TaskConfig`` of the card's task with the card's ``CONFIG_KEYS`` (the env's defaults where
    absent); ValueError (from ``TaskConfig.build``) naming the bad key or value: ``Card.config``."""
    return as_card(card).config


def lookahead_times(config: Any) -> tuple[float, ...]:
    """How far ahead (s) each look-ahead column of ``config``'s track observation shows the reference."""
    return tuple(round(k * config.control_period, 9) for k in config.lookahead)


def task_of(card: CardLike) -> str:
    """The task (``station``, ``track`` or ``intervention``) an agent's card says it was trained on; cards before the
    track task say none: ``station`` (``Card.task``)."""
    return as_card(card).task


def amplitude_bias_error(residual_on: str | None, action_mode: str, key: str = "action_mode") -> str | None:
    """Why ``residual_on`` "amplitude_bias" cannot go with ``action_mode`` (None if it can), naming
    it as ``key``: the one message of every check (the card, the residual composer, train.py's
    entries and sweep spaces)."""
    if residual_on != "amplitude_bias" or action_mode == "flipper":
        return None
    return (
        f"residual_on 'amplitude_bias' needs {key} 'flipper', got {action_mode!r}: it moves each "
        "flipper's amplitude and bias"
    )


def heading_compose_error(compose: str) -> str:
    """Why ``residual_compose`` cannot go with ``residual_on`` "heading": the one message of every
    check (the card, the residual composer, train.py's config)."""
    return (
        f"residual_compose {compose!r} does not apply with residual_on 'heading': the expert's action is sent "
        "unchanged, nothing is composed; leave residual_compose out"
    )
