"""Ship trained agents and write their model cards from the generated leaderboard.

    python -m agents.cards ship RUN_DIR NAME [--best] [--replace]  # RUN_DIR/model.{pt,json,zip} -> agents/pretrained/NAME.*
    python -m agents.cards write [--results DIR ...]      # NAME.md for every shipped agent, from its track's results

A card holds the training command, timesteps, wall time, seed, what was selected, and the agent's
leaderboard numbers next to the expert's, all read from files the project's scripts wrote.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import stat
import sys
import tempfile
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import Discriminator, Field, Tag, model_validator
from typing_extensions import Self

from agents.algos import ALGOS, AlgoName, lstm_size, policy_key_error
from agents.card_fields import (  # noqa: F401 (names of this module's API)
    ACTIVATIONS,
    TRAIN_SUITES,
    Activation,
    Card,
    CardLike,
    TrainSuite,
    amplitude_bias_error,
    as_card,
    card_config,
    heading_compose_error,
    residual_options,
    task_of,
)
from agents.commands import typed_command
from agents.memory import MemoryOptions
from ubvms_gym.cli import exits_on_write_failure
from ubvms_gym.io import atomic_write, open_regular, read_json, safe_name, short
from ubvms_gym.tasks import TaskName, is_default
from ubvms_gym.validation import Integer, Model, Number, StrictBool, validated

PRETRAINED = Path(__file__).resolve().parent / "pretrained"
#: A card is a few kB (architecture, training record, scores); anything near this bound is not one.
MAX_CARD_BYTES = 1_000_000
CARD_METRICS = ("return", "iae", "rms_pos", "rms_psi", "chattering", "failure")
#: A model named ``NAME__sK`` is training seed ``K`` of configuration ``NAME``.
SEEDED_NAME = re.compile(r"^(?P<config>.+)__s(?P<seed>[0-9]+)$")


def configuration(name: str) -> tuple[str, int | None]:
    """``(configuration, training seed)`` of an entrant name: ``"ppo__s2"`` -> ``("ppo", 2)``,
    ``"pid"`` -> ``("pid", None)``."""
    m = SEEDED_NAME.match(name)
    return (m["config"], int(m["seed"])) if m else (name, None)


def check_seeded_name(name: str, card: dict[str, Any], card_path: Path) -> None:
    """ValueError naming ``card_path`` if ``name`` is ``NAME__sK`` and the card's ``seed`` is not ``K``
    (a run trained with seed 0 would count as seed K)."""
    conf, k = configuration(name)
    seed = card.get("seed")
    if k is None or (isinstance(seed, int) and not isinstance(seed, bool) and seed == k):
        return
    said = f"its card's seed is {short(seed)}" if seed is not None else "its card states no seed"
    fix = f"; name it {conf}__s{seed}" if isinstance(seed, int) and not isinstance(seed, bool) else ""
    raise ValueError(f"{card_path}: the name {name!r} says training seed {k}, but {said}{fix}")


def check_ship_name(run_dir: Path, name: str, best: bool) -> None:
    """Before ``ship``: ValueError if ``name`` is a baseline's (``baselines.available()``, of any task)
    or ``BASELINE__sK`` (the leaderboard scores every baseline and groups ``NAME__sK`` under ``NAME``:
    a model shipped as ``zero`` or ``pid__s0`` made every leaderboard run exit 2, "two entrants are
    named"), or if ``name`` is ``NAME__sK`` and the card it would ship (the run's ``model.json``, with
    ``best`` its ``best/best_model.json``) states another seed; a missing card is left to ``ship``,
    which names it."""
    import baselines

    conf, seed = configuration(name)
    if conf in baselines.available():
        what = "the name of a baseline" if seed is None else f"training seed {seed} of the baseline {conf!r}"
        raise ValueError(
            f"NAME {name!r} is {what} (baselines.available()): the leaderboard scores every baseline, "
            f"so it would have two entrants named {conf!r}; ship the model under another name"
        )
    if seed is None:
        return
    card_path = (run_dir / "best" / "best_model" if best else run_dir / "model").with_suffix(".json")
    if card_path.exists():
        check_seeded_name(name, read_card_file(card_path), card_path)


#: The largest ``obs_norm.clip``: the normalised observation is cast to float32 and fed to the
#: network, so it must stay far inside float32 (3.4e38); VecNormalize's ``clip_obs`` is 10 here
#: (agents/training.py), SB3's default 10. A card of ``clip: 1e300`` (``var: 0``, ``eps: 1e-300``)
#: passed and its policy gave NaN: the quotient 1e150 passed the clip, the float32 cast made it inf
#: and the network inf - inf. Within (0, 1e6] the output is finite whatever ``eps`` is: ``var + eps > 0``
#: leaves no 0/0, and a quotient that overflows float64 is inf, clipped (``ObsNormalizer``). So
#: ``eps`` keeps its bound >= 0 (VecNormalize's ``epsilon`` is 1e-8; a card of ``eps: 0`` with
#: ``var > 0`` is a fine normaliser).
MAX_OBS_CLIP = 1e6


class ObsNorm(Model):
    """Frozen VecNormalize statistics: ``clip((obs - mean) / sqrt(var + eps), -clip, clip)``."""

    mean: tuple[Number, ...]
    var: tuple[Annotated[Number, Field(ge=0.0)], ...]
    clip: Annotated[Number, Field(gt=0.0, le=MAX_OBS_CLIP)]
    eps: Annotated[Number, Field(ge=0.0)]

    @model_validator(mode="after")
    def _divides(self) -> ObsNorm:
        """``var + eps > 0``: the normaliser divides by ``sqrt(var + eps)`` (the lengths are checked
        against the observation later, naming both)."""
        for i, v in enumerate(self.var):
            if not v + self.eps > 0.0:
                raise ValueError(f"var[{i}] + eps must be > 0 (it divides by their root), got {v} + {self.eps}")
        return self


_Width = Annotated[Integer, Field(ge=1, le=4096)]
#: The most hidden layers a network of a card (or a hyperparameter file) may have; at least one:
#: the weights of a network without hidden layers (a linear policy) are not loaded.
MAX_LAYERS = 8
_Layers = Annotated[
    list[_Width],
    Field(min_length=1, max_length=MAX_LAYERS, description=f"a list of 1 to {MAX_LAYERS} layer widths (1..4096)"),
]
#: The networks a ``net_arch`` mapping names, per algorithm (PPO: policy and value; SAC, TQC: actor
#: and critic): SB3 ignores another key and gives a missing PPO network no hidden layer.
NET_KEYS = {name: a.net_keys for name, a in ALGOS.items()}
#: ``log_std_init``'s range: SB3's bounds of a log standard deviation (``LOG_STD_MIN``, ``LOG_STD_MAX``);
#: beyond them PPO's Gaussian overflows to NaN in its first update (50 did).
LOG_STD_RANGE = (-20.0, 2.0)


def net_arch_error(algo: str, net_arch: Any) -> str | None:
    """Why a ``net_arch`` mapping does not fit ``algo`` (its keys not exactly ``NET_KEYS[algo]``), or None."""
    want = NET_KEYS[algo]
    if not isinstance(net_arch, dict) or sorted(net_arch) == sorted(want):
        return None
    return (
        f"policy_kwargs.net_arch of {algo} must map exactly {list(want)} to layer lists, got the keys "
        f"{sorted(net_arch)}"
    )


def recurrent_error(algo: str, expert: str | None, memory: bool) -> str | None:
    """Why a recurrent algorithm cannot have a residual's expert or a plain agent's memory, or None:
    its memory is the LSTM's state, which neither the residual's composition nor ``memory``'s
    wrapper carries."""
    if ALGOS[algo].lstm is None:
        return None
    if expert is not None:
        return f"algo {algo!r} is recurrent: a residual (expert {expert!r}) is trained with a feed-forward algo"
    if memory:
        return f"algo {algo!r} is recurrent (its LSTM is its memory): leave memory out"
    return None


class PolicyArch(Model):
    """The SB3 ``policy_kwargs`` that shape the network: enough to rebuild it around its weights."""

    net_arch: (
        Annotated[
            Annotated[_Layers, Tag("list")] | Annotated[dict[Literal["pi", "vf", "qf"], _Layers], Tag("mapping")],
            Discriminator(lambda v: "mapping" if isinstance(v, dict) else "list"),
            Field(
                description=f"a list of layer widths (1..4096, at most {MAX_LAYERS}) or a mapping of pi, vf, qf to such "
                "lists; not empty (a network without hidden layers is not loaded)"
            ),
        ]
        | None
    ) = None  # None: the algorithm's default
    activation_fn: Activation | None = None  # None: the algorithm's default
    log_std_init: (
        Annotated[
            Number,
            Field(ge=LOG_STD_RANGE[0], le=LOG_STD_RANGE[1], description="a number in [-20, 2] (SB3's log std bounds)"),
        ]
        | None
    ) = None
    ortho_init: StrictBool | None = None  # PPO's initialisation only; the weights do not depend on it
    use_sde: Literal[False] = False
    n_critics: Annotated[Integer, Field(ge=1, le=10)] | None = None  # SAC and TQC only (default 2)
    n_quantiles: Annotated[Integer, Field(ge=1, le=100)] | None = None  # TQC only (default 25)
    lstm_hidden_size: Annotated[Integer, Field(ge=1, le=1024)] | None = None  # recurrent_ppo only (default 256)
    n_lstm_layers: Annotated[Integer, Field(ge=1, le=4)] | None = None  # recurrent_ppo only (default 1)


class ModelCard(Model):
    """``NAME.json`` beside a model zip, as ``train.py`` and ``ship`` write it.

    Loading needs ``algo`` (and a residual's ``expert`` and ``residual_scale``); a residual's
    ``residual_compose``, ``observer_rate``, ``history`` and ``residual_on`` (``agents.residual``)
    are absent from cards written before those options existed, which means ``"clip"``, false, 0 and ``"action"`` (a
    heading card has no ``residual_compose``; its ``residual_scale`` is in rad). The rest documents the run (the
    markdown card shows it) and is optional.
    """

    algo: AlgoName
    env_kwargs: dict[str, Any] = {}
    expert: str | None = None  # a baselines name: the model is a residual on it
    residual_scale: Annotated[Number, Field(gt=0.0, le=2.0)] | None = None
    env_id: Annotated[str, Field(pattern=r"^UBVMS-[A-Za-z0-9_-]+-v[0-9]+$", description="a UBVMS-...-vN env id")] | None = None  # fmt: skip
    seed: Integer | None = None
    timesteps: Annotated[Integer, Field(ge=0)] | None = None
    wall_time_s: Annotated[Number, Field(ge=0.0)] | None = None
    command: str | None = None
    train_suite: Annotated[
        TrainSuite, Field(description=f"a training suite, one of {list(TRAIN_SUITES)} (never a test suite)")
    ] = "train"
    obs_norm: ObsNorm | None = None
    selected: str = "final model"
    run: str | None = None
    policy_kwargs: PolicyArch = PolicyArch()
    updates: Annotated[Integer, Field(ge=0)] | None = None  # SB3's gradient updates (``_n_updates``)
    residual_compose: Literal["clip", "allocate"] | None = None  # None: "clip"
    observer_rate: StrictBool | None = None  # None: false
    history: Annotated[Integer, Field(ge=0, le=32)] | None = None  # None: 0
    residual_on: Literal["action", "heading", "amplitude_bias"] | None = None  # None: "action"
    action_init: list[Number] | None = None  # a plain agent's initial mean action (train.py's ``action_init``)
    memory: MemoryOptions | None = None  # a plain agent's memory (``agents.memory``); None: none
    task: TaskName | None = None  # None: "station" (every card before the track task)

    @model_validator(mode="after")
    def _residual_has_its_scale(self) -> Self:
        if self.expert is not None and self.residual_scale is None:
            raise ValueError(f"a residual card (expert {self.expert!r}) needs residual_scale")
        mode = self.env_kwargs.get("action_mode", "flipper")
        if self.residual_compose == "allocate" and mode != "wrench":
            raise ValueError(
                f"residual_compose 'allocate' needs env_kwargs.action_mode 'wrench', got {mode!r} "
                "(flipper actions have no wrench to saturate)"
            )
        if self.residual_on == "heading" and self.residual_compose is not None:
            raise ValueError(heading_compose_error(self.residual_compose))
        why = amplitude_bias_error(self.residual_on, mode, key="env_kwargs.action_mode")
        if why:
            raise ValueError(why)
        given = [k for k in ("residual_scale", *RESIDUAL_KEYS) if getattr(self, k) is not None]
        if self.expert is None and given:
            verb = "belongs" if len(given) == 1 else "belong"
            raise ValueError(f"{', '.join(given)} {verb} to a residual card, which names its expert")
        if self.expert is not None and self.memory is not None and self.memory.active:
            raise ValueError("memory belongs to a plain card; a residual card has its own history")
        why = recurrent_error(self.algo, self.expert, self.memory is not None and self.memory.active)
        if why:
            raise ValueError(why)
        arch = net_arch_error(self.algo, self.policy_kwargs.net_arch)
        if arch:
            raise ValueError(arch)
        keys = policy_key_error(self.algo, self.policy_kwargs.model_dump(exclude_none=True))  # SB3: a TypeError
        if keys:
            raise ValueError(keys)
        return self


#: A residual card's options of composition and observation (``agents.residual.ResidualOptions``).
RESIDUAL_KEYS = ("residual_compose", "observer_rate", "history", "residual_on")


def load_card(path: Path) -> Card:
    """The card at ``path`` (JSON) read once, checked against ``ModelCard`` and its interface
    (``check_interface``), as a ``Card`` whose task, ``TaskConfig`` and residual options are built;
    errors name the file and key."""
    raw = read_json(path, "a model card", limit=MAX_CARD_BYTES)
    card = Card(raw, validated(ModelCard, raw, str(path), what="a model card"))
    check_interface(card, path)
    card.residual  # noqa: B018 (built here, once)
    return card


def read_card_file(path: Path) -> dict[str, Any]:
    """The card at ``path`` (JSON), checked against ``ModelCard``; errors name the file and key.
    The mapping as written (``load_card``'s ``raw``), the caller's to change."""
    return load_card(path).raw


def check_env_kwargs(card: CardLike, path: Path) -> None:
    """The card's ``env_kwargs`` are keywords its task's env takes, in their ranges (the env's own spec,
    as a hyperparameter entry's are checked: ``agents.training.check_entry``; a residual's options are
    the card's own keys, not env keywords), and its ``env_id`` the one of its task and expert; else
    ValueError naming the file and the key."""
    from agents.env_kwargs import ENV_IDS, env_kwargs_models

    card = as_card(card)
    task, residual = card.task, card.get("expert") is not None
    validated(env_kwargs_models()[ENV_IDS[(task, False)]], card.get("env_kwargs", {}), f"{path}: env_kwargs")
    want = ENV_IDS[(task, residual)]
    if card.get("env_id") is not None and card["env_id"] != want:
        of_task = f"task {task!r}" if "task" in card else "task 'station' (it gives none)"
        of_expert = f"expert {card['expert']!r}" if residual else "no expert"
        raise ValueError(
            f"{path}: env_id {card['env_id']!r} contradicts the card's {of_task} and {of_expert}, whose env is {want!r}"
        )


def check_interface(card: CardLike, path: Path) -> None:
    """The card's action interface (``env_kwargs.action_mode``, ``thrust_model``) and, for the track
    task, observation keywords (``lookahead``, ``control_period``) are ones the env has, and a
    residual's ``expert`` a baseline of its task; else ValueError naming the file."""
    import baselines

    card = as_card(card)
    try:
        card.config  # noqa: B018 (built once: a bad key raises)
    except ValueError as exc:
        raise ValueError(f"{path}: env_kwargs: {exc}") from None
    check_env_kwargs(card, path)
    expert, valid = card.get("expert"), baselines.available(card.task)
    if expert is not None and expert not in valid:
        raise ValueError(f"{path}: expert {short(expert)}: unknown baseline for the {card.task} task; valid: {valid}")


#: The files ``ship`` publishes, in the order it renames them into place.
SHIPPED = (".pt", ".zip", ".json")


def _kind(mode: int) -> str:
    """What a path of ``stat`` mode ``mode`` that is not a regular file is, for messages."""
    kinds = ((stat.S_ISDIR, "a folder"), (stat.S_ISLNK, "a symbolic link"), (stat.S_ISFIFO, "a named pipe (FIFO)"))
    return next((text for test, text in kinds if test(mode)), "a special file")


def check_destinations(dest: Path, name: str, replace: bool) -> list[Path]:
    """The files of ``NAME`` already in ``dest`` (``NAME.pt``, ``.zip``, ``.json``, ``.md``), each checked to be
    a regular file (not a folder, link or pipe), which ``ship`` may replace; ValueError naming the path
    otherwise, or naming the files when any exists and ``replace`` is false. Writes nothing."""
    if dest.exists() and not dest.is_dir():
        raise ValueError(f"{dest}: is a file, not a folder (ship writes NAME.pt, .zip and .json into it)")
    present = []
    for suffix in (*SHIPPED, ".md"):
        path = dest / f"{name}{suffix}"
        try:
            mode = os.lstat(path).st_mode
        except FileNotFoundError:
            continue
        if not stat.S_ISREG(mode):
            raise ValueError(
                f"{path}: {_kind(mode)}, not a regular file: ship replaces only files it wrote; move it away first"
            )
        present.append(path)
    if present and not replace:
        raise ValueError(
            f"{dest / name}: already shipped ({', '.join(p.name for p in present)}); give --replace to replace it "
            f"(its {name}.md, which describes the old model, is removed)"
        )
    return present


def _set_aside(path: Path, backup: Path) -> None:
    """A copy of ``path`` at ``backup`` (a hard link where the file system has them): ``path`` stays in place."""
    try:
        os.link(path, backup)
    except OSError:
        shutil.copy2(path, backup)


def _publish(staged: dict[Path, Path], stale: list[Path], work: Path) -> None:
    """Rename each staged file (``staged``: destination -> staged file) onto its destination, then remove
    ``stale``. What each destination held is first set aside in ``work``; on an ``OSError`` every destination
    is put back as it was and a ValueError names the destination that failed."""
    before = {path: work / f"{path.name}.old" if path.exists() else None for path in [*staged, *stale]}
    done: list[Path] = []
    current = next(iter(staged))
    try:
        for path, backup in before.items():
            current = path
            if backup is not None:
                _set_aside(path, backup)
        for path, tmp in staged.items():
            current = path
            os.replace(tmp, path)
            done.append(path)
        for path in stale:
            current = path
            path.unlink()
    except OSError as exc:
        for path, backup in before.items():
            if backup is not None:
                os.replace(backup, path)
            elif path in done:
                path.unlink()
        raise ValueError(
            f"{current}: cannot write: {exc.strerror or exc}; {current.parent} was left as it was"
        ) from None


def ship(run_dir: Path, name: str, best: bool, dest: Path | None = None, *, replace: bool = False) -> Path:
    """Copy a run's final (or best-on-train-suite) model and card to ``dest/NAME.{pt,json,zip}``.

    The weights ``.pt`` (what ``load_policy`` reads), the card and the SB3 zip (for SB3's own
    tools) are all required, as ``train.py`` writes them. Everything is checked first (the card,
    its ``command``, the weights against the card, then the destinations: ``check_destinations``);
    then the three files are staged in a temporary folder in ``dest`` and renamed into place, and on
    a failure the files already renamed are put back, so ``dest`` is left as it was. A name already
    shipped is refused unless ``replace``; replacing it also removes its ``NAME.md`` (the model card
    of the old model, which ``python -m agents.cards write`` writes again from the new leaderboard).
    Returns the ``.pt``. ``name`` must be a safe file name (``ubvms_gym.io.safe_name``): the files
    stay in ``dest`` (default ``PRETRAINED``).
    """
    from agents.weights import load_safe_policy

    check_ship_name(run_dir, name, best)
    dest = PRETRAINED if dest is None else dest

    safe_name(name, "NAME")
    src = run_dir / "best" / "best_model" if best else run_dir / "model"
    if not all(src.with_suffix(s).exists() for s in (".zip", ".json", ".pt")):
        raise ValueError(f"{run_dir}: no {src.name}.zip with its card {src.name}.json and weights {src.name}.pt")
    card_path = src.with_suffix(".json")
    card = read_card_file(card_path)
    if not isinstance(card.get("command"), str):
        raise ValueError(
            f"{card_path}: command must be the training command (a string), got {short(card.get('command'))}"
        )
    try:
        card["command"] = typed_command(card["command"])
    except ValueError as exc:  # shlex: "No closing quotation", "No escaped character"
        raise ValueError(f"{card_path}: command {short(card['command'])} is no command line: {exc}") from None
    load_safe_policy(card, src.with_suffix(".pt"), card_path)  # the weights, checked against the card
    open_regular(src.with_suffix(".zip")).close()  # a named pipe would block the copy
    card.setdefault("selected", "final model")
    card["run"] = run_dir.name
    present = check_destinations(dest, name, replace)
    dest.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(dir=dest, prefix=f".{name}.ship-"))
    try:
        staged = {dest / f"{name}{suffix}": work / f"{name}{suffix}" for suffix in SHIPPED}
        for suffix in SHIPPED:
            if suffix == ".json":
                (work / f"{name}.json").write_text(json.dumps(card, indent=1))
            else:
                shutil.copyfile(src.with_suffix(suffix), work / f"{name}{suffix}")
        stale = [p for p in present if p.suffix == ".md"]
        _publish(staged, stale, work)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    for path in stale:
        print(
            f"removed {path}: it described the replaced model; write it again with python -m agents.cards write",
            file=sys.stderr,
        )
    return dest / f"{name}.pt"


def _fmt(stat: dict[str, float]) -> str:
    shown = stat["n"] and stat["mean"] is not None and stat["std"] is not None  # null: non-finite
    return f"{stat['mean']:.4g} ± {stat['std']:.2g}" if shown else "—"


def card_markdown(name: str, card: dict[str, Any], results: dict[str, Any]) -> str:
    """The card of model ``name`` (a ``NAME__sK`` model: the row of its configuration, all seeds)
    beside the leaderboard's best classical entrants and the paper's law."""
    agg = results["aggregate"]
    conf, seed = configuration(name)
    rank = results["ranking"].index(conf) + 1 if conf in results["ranking"] else None
    relative = results.get("relative_score") or {}  # null: no classical entrant was scored
    entry = relative.get("entrants", {}).get(conf)
    lines = [
        f"# {name}",
        "",
        f"- algorithm: {ALGOS[card['algo']].cls_name}"
        + (
            f", residual on `{card['expert']}` (scale {card['residual_scale']}{_scale_unit(card)})"
            if card.get("expert")
            else ""
        )
        + _options_text(card),
        f"- env id: `{card['env_id']}`, env keywords: `{card.get('env_kwargs', {})}`, trained on the `{card.get('train_suite', 'train')}` suite",
        *([f"- started at the mean action `{card['action_init']}` (`action_init`)"] if card.get("action_init") else []),
        f"- timesteps: {card['timesteps']:,}; wall time on the 2-core machine: {card['wall_time_s'] / 60:.1f} min; seed {card['seed']}",
        f"- selected: {card.get('selected', 'final model')}",
        f"- command: `{card['command']}`",
        "",
        f"## Leaderboard (suite `{results['suite']}`, seeds {results['seeds'][0]}..{results['seeds'][-1]}, generated)",
        "",
    ]
    if seed is not None:
        lines += [f"Training seed {seed} of configuration `{conf}`: its row pools all its training seeds.", ""]
    lines.append(f"Rank {rank} of {len(results['ranking'])}." if rank else "Not on this leaderboard.")
    if entry:
        lo, hi = entry["ci"]
        lines.append(
            f"Relative score IQM {entry['iqm']:.3f} [{lo:.3f}, {hi:.3f}], P(improvement) {entry['p_improvement']:.2f} "
            f"over the best classical entrant ({entry['training_seeds']} training seed(s))."
        )
    lines += ["", "| entrant | " + " | ".join(CARD_METRICS) + " |", "|" + "---|" * (len(CARD_METRICS) + 1)]
    references = dict.fromkeys([*relative.get("reference", {}).values(), card.get("expert") or "dobc_antsmc"])
    for who in [conf, *references]:
        if who in agg:
            lines.append(f"| `{who}` | " + " | ".join(_fmt(agg[who][m]) for m in CARD_METRICS) + " |")
    lines.append("")
    return "\n".join(lines)


def _scale_unit(card: dict[str, Any]) -> str:
    """`` rad`` for a heading residual (its scale is the largest heading offset); for an
    amplitude-and-bias one, its unit and columns; none otherwise (action units)."""
    on = card.get("residual_on")
    if on == "heading":
        return " rad"
    return " action units, on each flipper's amplitude and bias only" if on == "amplitude_bias" else ""


def _options_text(card: dict[str, Any]) -> str:
    """The residual options a card states (none for cards written before those options existed),
    a plain agent's memory, and a recurrent one's LSTM."""
    given = [f"{k} {card[k]!r}" for k in RESIDUAL_KEYS if card.get(k) is not None]
    memory = {k: v for k, v in (card.get("memory") or {}).items() if v}
    given += [f"memory {memory}"] if memory else []
    lstm = lstm_text(card)
    given += [lstm] if lstm else []
    return "; " + ", ".join(given) if given else ""


def lstm_text(card: dict[str, Any]) -> str | None:
    """A recurrent card's LSTM in words (the model card's and the learning report's), else None."""
    size = lstm_size(card["algo"], card.get("policy_kwargs"))
    return None if size is None else f"an LSTM of {size[0]} units in {size[1]} layer(s)"


def track_of(kw: dict[str, Any]) -> dict[str, str] | None:
    """The leaderboard track an agent trained with env keywords ``kw`` (its card's ``env_kwargs``) is
    scored on: None (the default track) under the env's default thrust model, else its
    ``{action_mode, thrust_model}`` (the env's defaults where absent)."""
    from ubvms_gym.sim.params import THRUST_MODELS
    from ubvms_gym.sim.task import ACTION_MODES

    model = kw.get("thrust_model", THRUST_MODELS[0])
    return (
        None
        if model == THRUST_MODELS[0]
        else {"action_mode": kw.get("action_mode", ACTION_MODES[0]), "thrust_model": model}
    )


def write_cards(results_dirs: Path | list[Path], dest: Path = PRETRAINED) -> list[Path]:
    """``NAME.md`` for every card in ``dest``, each from the results of its own track (``track_of``)
    and task (``task_of``) among ``results_dirs`` (their ``results.json``). Every card is checked
    before any page is written: one whose track none of them holds is refused, and so, for the
    shipped cards (``dest`` PRETRAINED), is one read from a run that is not the full default run of
    its leaderboard (``agents.results.run_gaps``)."""
    from agents.results import run_gaps

    dirs = [results_dirs] if isinstance(results_dirs, Path) else list(results_dirs)
    missing = [str(d) for d in dirs if not (d / "results.json").is_file()]
    if missing:
        raise ValueError(f"no results.json in {missing}: run leaderboard.py for that track first")
    sets = [_card_results(d) for d in dirs]
    pages = []
    for path in sorted(dest.glob("*.json")):
        card = read_card_file(path)
        track, task = track_of(card.get("env_kwargs", {})), task_of(card)
        found = [(d, r) for d, r in zip(dirs, sets) if r.get("track") == track and r.get("task", "station") == task]
        if not found:
            where = "the default track" if track is None else f"the track {track}"
            where += "" if is_default(task) else f" of the {task} task"
            raise ValueError(
                f"{path.name}: its agent is scored on {where}, which none of {[str(d) for d in dirs]} holds"
            )
        source, results = found[0]
        gaps = run_gaps(results) if dest.resolve() == PRETRAINED.resolve() else []
        if gaps:
            raise ValueError(
                f"{source / 'results.json'}: {', '.join(gaps)}: a partial run would rewrite the shipped card "
                f"{path.with_suffix('.md').name}; write the cards from the full run (make leaderboard)"
            )
        pages.append((path.with_suffix(".md"), card_markdown(path.stem, card, results)))
    return [atomic_write(page, text) for page, text in pages]


def _card_results(folder: Path) -> dict[str, Any]:
    """``folder``'s ``results.json`` checked to hold what a card reads (``ubvms_gym.eval.results``), each
    entrant's aggregate with every one of ``CARD_METRICS``; ValueError naming the file and the key."""
    from ubvms_gym.eval.results import read_results

    data = read_results(folder, "cards")
    for who, stats in data["aggregate"].items():
        missing = [m for m in CARD_METRICS if m not in stats]
        if missing:
            raise ValueError(f"{folder / 'results.json'}: aggregate[{who!r}] has no {missing} (a card shows each)")
    return data


@exits_on_write_failure("cards.py")
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("ship", help="copy a run's model into agents/pretrained")
    s.add_argument("run_dir", type=Path)
    s.add_argument("name")
    s.add_argument("--best", action="store_true", help="the best model on the train-suite evaluation")
    s.add_argument(
        "--replace",
        action="store_true",
        help="replace NAME if it is already shipped (its NAME.md, which describes the old model, is removed)",
    )
    w = sub.add_parser("write", help="write NAME.md cards from a leaderboard's results.json")
    w.add_argument(
        "--results",
        type=Path,
        nargs="+",
        default=[
            Path("results"),
            Path("results_flipper_flapping"),
            Path("results_track"),
            Path("results_intervention"),
        ],
        help="leaderboard folders; each card reads the one of its track (default: results results_flipper_flapping "
        "results_track results_intervention)",
    )
    args = p.parse_args(argv)
    try:
        if args.cmd == "ship":
            written = [ship(args.run_dir, args.name, args.best, replace=args.replace)]
        else:
            written = write_cards(args.results)
    except (ValueError, OSError) as exc:  # OSError: a copy failed (no space left), naming its file
        p.error(str(exc))
    for path in written:
        print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
