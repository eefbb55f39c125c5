"""train.py's training core: resolve a configuration, build the envs and the model, learn, write the run.

``train.py`` is its command line and ``agents.sweep`` its other caller (each trial of a sweep is one
``train`` call), so a sweep trains with exactly train.py's code path. The run folder's layout is in
train.py's docstring.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal, TypedDict, cast

import numpy as np

from agents.algos import ALGOS, DEFAULT_QUANTILES, AlgoName, lstm_size, policy_key_error
from agents.card_fields import TRAIN_SUITES, TrainSuite  # noqa: F401 (the training API's names)
from agents.cards import ACTIVATIONS, amplitude_bias_error, heading_compose_error, net_arch_error
from agents.commands import PATH_FLAGS, ROOT, command_line, empty_path_flag  # noqa: F401 (the training API's names)
from agents.env_kwargs import (  # noqa: F401 (the training API's names)
    ENV_IDS,
    INTERVENTION_ID,
    INTERVENTION_RESIDUAL_ID,
    RESIDUAL_ID,
    STATION_ID,
    TRACK_ID,
    TRACK_RESIDUAL_ID,
    env_kwargs_models,
)

if TYPE_CHECKING:
    from pydantic import ConfigDict

    from ubvms_gym.validation import Model

HYPERPARAMS = Path(__file__).resolve().parent / "hyperparams"
#: The repository's root (where train.py is): commands are recorded relative to it.
#: Keys of a hyperparameter entry that are not SB3 constructor arguments.
META_KEYS = {"n_timesteps", "policy", "n_envs", "env_kwargs", "normalize", "action_init", "memory"}
DEFAULT_EVAL_FREQ = 50_000
DEFAULT_CHECKPOINT_FREQ = 20_000
DEFAULT_EXPERT = "dobc_antsmc"
#: The most sub-envs per train scenario a hyperparameter file (or a sweep's space) may ask for.
MAX_ENVS_PER_SCENARIO = 10_000
#: The most torch threads ``--threads`` may ask for (torch crashed starting 100,000).
MAX_THREADS = 256
#: The most env steps a PPO rollout may hold (``n_steps`` x the run's sub-envs): PPO stores a whole
#: rollout before it trains (100 B a step on the station task, a few kB with a long residual history).
MAX_ROLLOUT_STEPS = 1_000_000
#: The most bytes a RecurrentPPO rollout's LSTM states may take (sb3-contrib's rollout buffer keeps
#: the actor's and the critic's ``h`` and ``c`` of every step: 16 B per step, layer and unit).
MAX_LSTM_STATE_BYTES = 2_000_000_000
#: The lock file of a run folder: one process at a time trains in it (``RunLock``).
LOCK_FILE = ".lock"
#: Scenarios of the train suite: a hyperparameter file's ``n_envs`` (and the evaluation's one
#: episode a scenario) are per scenario of it; a suite of fewer scenarios keeps the same totals.
TRAIN_SCENARIOS = 6
#: How SB3's annotations are checked: classes (ActionNoise, buffers) only by isinstance.
_SB3_TYPES: ConfigDict = {"arbitrary_types_allowed": True}


@dataclass
class Args:
    """Train PPO, SAC, TQC or RecurrentPPO (optionally residual on a baseline) on a train suite of UBVMS-Station-v0,
    UBVMS-Track-v0 or UBVMS-Intervention-v0."""

    algo: AlgoName = "sac"
    """ppo, sac, tqc (sb3-contrib's Truncated Quantile Critics) or recurrent_ppo (sb3-contrib's RecurrentPPO, an LSTM policy)"""
    residual: str | None = None
    """train a residual on this baseline (flag alone: dobc_antsmc)"""
    timesteps: int | None = None
    """total env steps (default: the YAML's n_timesteps)"""
    seed: int = 0
    """seed of the model and the training envs"""
    n_envs: int | None = None
    """sub-envs per scenario (default: the YAML's n_envs, per scenario of the six-scenario train suite: x6 on train_wide)"""
    out: Path = Path("runs")
    """folder in which the run folder is created"""
    resume: Path | None = None
    """run folder to continue from its last checkpoint"""
    hyperparams: Path | None = None
    """YAML file (default agents/hyperparams/{algo}.yml)"""
    eval_freq: int | None = None
    """evaluate on the training suite every N steps (0: never)"""
    checkpoint_freq: int | None = None
    """checkpoint every N steps"""
    snapshot_freq: int | None = None
    """also keep the policy every N steps in snapshots/ (weights and card, each loadable by agents.load_policy;
    the initial and the final policy too), for ubvms-snapshots' learning curves (default: none)"""
    threads: int = 1
    """torch threads"""
    progress: bool = True
    """show a progress bar (--no-progress to hide)"""
    suite: TrainSuite = "train"
    """scenario suite to train and evaluate on: the six train scenarios, the randomised train_wide,
    track_train (UBVMS-Track-v0) or intervention_train (UBVMS-Intervention-v0); never a test suite"""


def _residual_flag_alone(argv: list[str]) -> list[str]:
    """``--residual`` without a value means ``--residual dobc_antsmc`` (argparse's ``nargs="?"``)."""
    out: list[str] = []
    for i, arg in enumerate(argv):
        out.append(arg)
        if arg == "--residual" and (i + 1 == len(argv) or argv[i + 1].startswith("-")):
            out.append(DEFAULT_EXPERT)
    return out


#: Policies of an entry: the observations are one flat vector (RecurrentPPO's through an LSTM;
#: ``_check_policy_name`` pairs each with its algorithm).
POLICIES = ("MlpPolicy", "MlpLstmPolicy")


def _known_policy(name: str) -> str:
    if name not in POLICIES:
        raise ValueError(f"must be one of {list(POLICIES)}, got {name!r}")
    return name


def _entry_models() -> tuple[type[Model], dict[str, type[Model]]]:
    """The model of a hyperparameter entry and those of its ``env_kwargs`` by env id (``ENV_IDS``)."""
    from pydantic import AfterValidator, ConfigDict, Discriminator, Field, Tag

    from agents.memory import MemoryOptions
    from ubvms_gym.validation import Integer, Model, Number, StrictBool

    class Normalize(Model):
        norm_obs: StrictBool = True
        norm_reward: StrictBool = False
        unknown_keys = "must be true, false or a mapping of {valid} to booleans; unknown key(s) {keys}"

    _Count = Annotated[Integer, Field(ge=1, description="an integer >= 1")]

    class Entry(Model):
        """An RL Zoo entry: these keys, and SB3 constructor keywords (checked by ``sb3_kwargs``)."""

        model_config = ConfigDict(extra="allow", frozen=True)
        n_timesteps: _Count
        n_envs: Annotated[Integer, Field(ge=1, le=MAX_ENVS_PER_SCENARIO, description=f"an integer in [1, {MAX_ENVS_PER_SCENARIO}]")]  # per train scenario  # fmt: skip
        policy: Annotated[str, Field(description="a policy name"), AfterValidator(_known_policy)] = "MlpPolicy"
        normalize: Annotated[
            Annotated[StrictBool, Tag("bool")] | Annotated[Normalize, Tag("mapping")],
            Discriminator(lambda v: "bool" if isinstance(v, bool) else "mapping"),
            Field(description="true, false or a mapping of ['norm_obs', 'norm_reward'] to booleans"),
        ] = False
        env_kwargs: Annotated[dict[str, Any], Field(description="a mapping")] = {}
        action_init: list[Annotated[Number, Field(ge=-1.0, le=1.0)]] | None = None  # ``init_action_mean``
        memory: MemoryOptions | None = None  # a plain agent's memory (``agents.memory``)

    return Entry, env_kwargs_models()


def load_hyperparams(path: Path, env_id: str) -> dict[str, Any]:
    """The YAML entry for ``env_id``; errors name the file, the key and the reason."""
    from ubvms_gym.io import read_yaml, short

    data = read_yaml(path)
    if not isinstance(data, dict) or env_id not in data:
        raise ValueError(
            f"{path}: no entry for env id {env_id!r}; has {short(sorted(data, key=str) if isinstance(data, dict) else data)}"
        )
    return check_entry(data[env_id], env_id, f"{path}: {env_id}")


def check_entry(entry: Any, env_id: str, where: str) -> dict[str, Any]:
    """One hyperparameter entry checked (its keys and ``env_kwargs``); errors start with ``where``."""
    from ubvms_gym.validation import validated

    entry_model, kwargs_models = _entry_models()
    validated(entry_model, entry, where, what="the entry")
    entry = dict(entry)
    env_kwargs = entry.get("env_kwargs", {})
    validated(kwargs_models.get(env_id, kwargs_models[STATION_ID]), env_kwargs, f"{where}: env_kwargs")
    why = amplitude_bias_error(env_kwargs.get("residual_on"), env_kwargs.get("action_mode", "flipper"))
    if why:
        raise ValueError(f"{where}: env_kwargs: {why}")
    return entry


#: SB3 constructor arguments that train.py sets itself.
SET_BY_TRAIN = ("seed", "device", "tensorboard_log", "verbose")
#: SB3's gSDE keywords: refused (``use_sde`` but false), as a gSDE policy's weights are not loaded.
GSDE_KEYS = ("use_sde", "sde_sample_freq", "use_sde_at_warmup")


def sb3_kwargs(algo: str, entry: dict[str, Any], path: Path) -> dict[str, Any]:
    """Constructor keywords from the entry; unknown or mistyped ones are rejected with the file and key."""
    import inspect

    from pydantic import TypeAdapter, ValidationError

    from ubvms_gym.io import short

    cls = ALGOS[algo].cls()
    params = inspect.signature(cls.__init__).parameters
    valid = {p for p in params if not p.startswith("_")} - {"self", "env", "policy"}
    kw = {k: v for k, v in entry.items() if k not in META_KEYS}
    unknown = sorted(set(kw) - valid, key=str)
    if unknown:
        raise ValueError(f"{path}: unknown {algo} hyperparameter(s) {unknown}")
    fixed = sorted(set(kw) & set(SET_BY_TRAIN))
    if fixed:
        raise ValueError(
            f"{path}: {algo} hyperparameter(s) {fixed} are set by train.py (--seed, cpu, the run folder), not by the file"
        )
    for key, value in kw.items():
        # The keyword's own annotation in SB3, strictly: YAML gives no classes or callables.
        hint = params[key].annotation
        adapter = TypeAdapter(Any if hint is inspect.Parameter.empty else hint, config=_SB3_TYPES)
        try:
            adapter.validate_python(value, strict=True)
        except ValidationError:
            raise ValueError(
                f"{path}: {algo} hyperparameter {key!r} must be of type {hint}, got {value!r}{_number_hint(value)}"
            ) from None
    sde = [k for k in GSDE_KEYS if k in kw and not (k == "use_sde" and kw[k] is False)]
    if sde:
        raise ValueError(
            f"{path}: {algo} hyperparameter(s) {sde} (gSDE exploration, got {short({k: kw[k] for k in sde})}) are not "
            "supported: a gSDE policy's weights are not loaded (load_policy, the leaderboard); leave them out"
        )
    check_ranges(algo, kw, path)
    _check_policy_name(algo, entry, path)
    if not ALGOS[algo].off_policy:
        check_rollout(kw.get("n_steps", 2048), entry.get("n_envs", 1) * TRAIN_SCENARIOS, f"{path}: n_steps x n_envs",
                      algo, kw)  # fmt: skip
    pk = dict(kw.get("policy_kwargs") or {})
    if "activation_fn" in pk:
        name = pk["activation_fn"]
        if name not in ACTIVATIONS:
            raise ValueError(f"{path}: policy_kwargs.activation_fn {name!r} not one of {list(ACTIVATIONS)}")
    _check_policy_kwargs(algo, pk, path)
    if algo == "tqc":  # TQC's target keeps n_critics (n_quantiles - drop) quantiles: none left is a NaN loss
        quantiles = pk.get("n_quantiles") or DEFAULT_QUANTILES
        drop = kw.get("top_quantiles_to_drop_per_net", params["top_quantiles_to_drop_per_net"].default)  # TQC's: 2
        if drop >= quantiles:
            raise ValueError(
                f"{path}: tqc hyperparameter 'top_quantiles_to_drop_per_net' must be below policy_kwargs.n_quantiles "
                f"({quantiles}{'' if pk.get('n_quantiles') else ', the default'}), got {drop}"
                f"{'' if 'top_quantiles_to_drop_per_net' in kw else ', the default'}: each critic must keep a quantile"
            )
    if "activation_fn" in pk:
        from agents.weights import TORCH_ACTIVATIONS

        pk["activation_fn"] = TORCH_ACTIVATIONS[pk["activation_fn"]]
    if pk:
        kw["policy_kwargs"] = pk
    return kw


#: Ranges of SB3's numeric hyperparameters as ``(low, high, low excluded)``: beyond them SB3 fails
#: late (``batch_size: 0``, an AssertionError), trains on nonsense (``gamma: 1.5``) or on NaN.
#: ``n_steps`` is PPO's rollout length and SAC's n-step return.
HP_RANGES: dict[str, tuple[float, float, bool]] = {
    "learning_rate": (0.0, 1.0, True), "gamma": (0.0, 1.0, False), "gae_lambda": (0.0, 1.0, False),
    "tau": (0.0, 1.0, False), "clip_range": (0.0, 10.0, True), "clip_range_vf": (0.0, 1e6, True),
    "ent_coef": (0.0, 1e3, False), "vf_coef": (0.0, 1e3, False), "max_grad_norm": (0.0, 1e6, True),
    "target_kl": (0.0, 1e3, True), "target_entropy": (-1e3, 1e3, False), "n_steps": (1, 1_000_000, False),
    "batch_size": (1, 1_000_000, False), "n_epochs": (1, 10_000, False), "buffer_size": (1, 10_000_000, False),
    "learning_starts": (0, 10**9, False), "gradient_steps": (1, 10_000, False),
    "target_update_interval": (1, 10**9, False), "stats_window_size": (1, 1_000_000, False),
    "train_freq": (1, 10**9, False), "top_quantiles_to_drop_per_net": (0, 1000, False),
}  # fmt: skip
#: Hyperparameters where -1 is SB3's own setting (as many gradient steps as env steps), and the
#: strings SB3 reads for a number.
MINUS_ONE = ("gradient_steps",)
AUTO = {"ent_coef": "'auto' or 'auto_X' (X the initial value, in (0, 1000])", "target_entropy": "'auto'"}


def _range_text(key: str, algo: str) -> str:
    """``HP_RANGES[key]`` in words (``a number in (0, 1]``), with the special values ``algo`` takes."""
    low, high, low_open = HP_RANGES[key]
    shown = [str(int(x)) if float(x).is_integer() else f"{x:g}" for x in (low, high)]
    text = f"a number in {'(' if low_open else '['}{shown[0]}, {shown[1]}]"
    text += ", or -1" if key in MINUS_ONE else ""
    return text + (f", or {AUTO[key]}" if key in AUTO and ALGOS[algo].off_policy else "")


def _in_range(key: str, value: Any) -> bool:
    """Whether ``value`` (of the type SB3 annotates) is within ``HP_RANGES[key]``."""
    if isinstance(value, str):  # SB3's "auto" forms (the annotation allowed a string)
        if value == "auto":
            return key in AUTO
        return key == "ent_coef" and value.startswith("auto_") and 0.0 < _float(value[5:]) <= 1e3
    if isinstance(value, (list, tuple)):  # train_freq: (count, "step" or "episode")
        return len(value) == 2 and value[1] in ("step", "episode") and _in_range(key, value[0])
    low, high, low_open = HP_RANGES[key]
    if key in MINUS_ONE and value == -1:
        return True
    return (low < value if low_open else low <= value) and value <= high


def _number_hint(value: Any) -> str:
    """A hint for a number read as a string (YAML 1.1 reads ``1e-5`` so: its floats have a ``.`` and a
    signed exponent, ``1.0e-5``), or ``""`` for any other value."""
    if not isinstance(value, str) or not math.isfinite(_float(value)):
        return ""
    mantissa, e, exponent = value.strip().lower().partition("e")
    if not e:
        return " (a string; write it unquoted for a number)"
    fixed = f"{mantissa if '.' in mantissa else mantissa + '.0'}e{exponent if exponent[:1] in '+-' else '+' + exponent}"
    return f" (a string: YAML 1.1 reads {value.strip()} as one; write {fixed} for a number)"


def check_rollout(n_steps: int, envs: int, what: str, algo: str = "ppo", kw: dict[str, Any] | None = None) -> None:
    """ValueError naming ``what`` (the keys or flags) if a PPO rollout of ``n_steps`` steps on ``envs``
    sub-envs in all holds more than ``MAX_ROLLOUT_STEPS`` env steps, or (a recurrent ``algo``, its
    ``kw`` giving ``policy_kwargs``) more than ``MAX_LSTM_STATE_BYTES`` of LSTM states."""
    if n_steps * envs > MAX_ROLLOUT_STEPS:
        raise ValueError(
            f"{what} ask for a PPO rollout of {n_steps * envs} env steps ({n_steps} steps x {envs} sub-envs), more "
            f"than {MAX_ROLLOUT_STEPS}: PPO stores a whole rollout before it trains; lower n_steps or n_envs"
        )
    lstm = lstm_size(algo, (kw or {}).get("policy_kwargs"))
    if lstm is None:
        return
    units, layers = lstm
    size = 16 * n_steps * envs * units * layers  # h and c of actor and critic, float32, per step and layer
    if size > MAX_LSTM_STATE_BYTES:
        raise ValueError(
            f"{what} with policy_kwargs.lstm_hidden_size {units} and n_lstm_layers {layers} ask for a rollout "
            f"whose LSTM states take {size / 1e9:.3g} GB ({n_steps * envs} env steps x {layers} layers x {units} units "
            f"x 16 B), more than {MAX_LSTM_STATE_BYTES / 1e9:.3g}: {algo} stores them for the whole rollout; "
            "lower n_steps, n_envs or the LSTM"
        )


def _float(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        return math.nan


def check_ranges(algo: str, kw: dict[str, Any], path: Path) -> None:
    """Each numeric hyperparameter in ``kw`` within ``HP_RANGES``; ValueError naming the file, the
    key, the range and the value (NaN and inf are beyond every range)."""
    from ubvms_gym.io import short

    for key in sorted(set(kw) & set(HP_RANGES)):
        if kw[key] is not None and not isinstance(kw[key], bool) and not _in_range(key, kw[key]):
            raise ValueError(
                f"{path}: {algo} hyperparameter {key!r} must be {_range_text(key, algo)}, got {short(kw[key])}"
                + _number_hint(kw[key])
            )
    if not ALGOS[algo].off_policy and kw.get("normalize_advantage", True) and kw.get("batch_size", 64) < 2:
        raise ValueError(
            f"{path}: {algo} hyperparameter 'batch_size' must be >= 2 with normalize_advantage (advantages are "
            f"normalised over a minibatch), got {kw['batch_size']}"
        )


def _check_policy_name(algo: str, entry: dict[str, Any], path: Path) -> None:
    """The entry's ``policy`` is its algorithm's (``MlpPolicy``; RecurrentPPO's ``MlpLstmPolicy``)."""
    want = ALGOS[algo].sb3_policy
    if entry.get("policy", want) != want:
        raise ValueError(f"{path}: policy {entry['policy']!r} is not {algo}'s; {algo} trains {want!r}")


def _check_policy_kwargs(algo: str, pk: dict[str, Any], path: Path) -> None:
    """``policy_kwargs`` as the model card will hold them (``agents.cards.PolicyArch``): errors name the key."""
    from agents.cards import PolicyArch
    from ubvms_gym.validation import validated

    validated(PolicyArch, pk, f"{path}: policy_kwargs")
    arch = net_arch_error(algo, pk.get("net_arch"))
    if arch:
        raise ValueError(f"{path}: {arch}")
    keys = policy_key_error(algo, pk)
    if keys:
        raise ValueError(f"{path}: {keys}")


def make_vec_env(
    env_kwargs: dict[str, Any],
    residual: dict[str, Any] | None,
    n_per_scenario: int,
    seed: int,
    normalize: VecNormalizeKwargs | None,
    suite: str = "train",
    fixed: bool = False,
    memory: dict[str, Any] | None = None,
) -> Any:
    """A training suite (``suite``) as one SB3 VecEnv (plus residual or memory, and VecMonitor/VecNormalize wrappers).

    ``fixed``: reseed on every reset (evaluation: every evaluation sees the same episodes).
    ``memory``: a plain agent's ``agents.memory.MemoryOptions`` (a mapping), or None.
    """
    from stable_baselines3.common.vec_env import VecEnv, VecMonitor, VecNormalize

    from agents.memory import MemoryVecEnv, memory_options
    from agents.residual import ResidualVecEnv
    from ubvms_gym.envs.sb3 import SuiteVecEnv
    from ubvms_gym.sim import scenarios

    suite_env = SuiteVecEnv(scenarios.suite(suite), n_per_scenario, fixed_seed=seed if fixed else None, **env_kwargs)
    suite_env.seed(seed)
    venv: VecEnv = suite_env
    if residual:
        venv = ResidualVecEnv(venv, suite_env.config, **residual)
    opts = memory_options(memory, "memory")
    if opts.active:
        venv = MemoryVecEnv(venv, suite_env.config, opts)
    venv = VecMonitor(venv)
    if normalize:
        venv = VecNormalize(venv, clip_obs=10.0, **normalize)
    return venv


def suite_factor(suite: str) -> int:
    """Sub-envs per scenario of ``suite`` for one of the train suite's: ``train`` 1, ``train_wide``
    (one scenario) 6, so a run's batch and its evaluation episodes keep their totals."""
    from ubvms_gym.sim import scenarios

    return max(1, math.ceil(TRAIN_SCENARIOS / len(scenarios.suite(suite))))


class VecNormalizeKwargs(TypedDict, total=False):
    """VecNormalize's switches that an entry's ``normalize`` sets (``normalize_kwargs``)."""

    norm_obs: bool
    norm_reward: bool


def normalize_kwargs(entry: dict[str, Any]) -> VecNormalizeKwargs | None:
    """VecNormalize switches from the entry's ``normalize`` (true: observations only), or None."""
    norm = entry.get("normalize", False)
    if norm is True:
        return {"norm_obs": True, "norm_reward": False}
    return {"norm_obs": True, "norm_reward": False, **norm} if isinstance(norm, dict) and any(norm.values()) else None


def check_action_init(path: Path, env_id: str, entry: dict[str, Any], algo: str, residual: bool) -> None:
    """``action_init`` (a plain agent's initial mean action, ``init_action_mean``) fits the entry:
    one value per action of its ``action_mode`` in [-1, 1], inside (-1, 1) for SAC; errors name the key."""
    from ubvms_gym.sim.task import ACTION_MODES, TaskConfig

    values = entry.get("action_init")
    if values is None:
        return
    where = f"{path}: {env_id}: action_init"
    if residual:
        raise ValueError(f"{where}: a residual starts at its expert (its last layer zeroed); leave action_init out")
    mode = entry.get("env_kwargs", {}).get("action_mode", ACTION_MODES[0])
    dim = TaskConfig.build(action_mode=mode).action_dim
    if len(values) != dim:
        raise ValueError(f"{where}: {len(values)} values, but action_mode {mode!r} has {dim} actions")
    if ALGOS[algo].squash and any(abs(v) >= 1.0 for v in values):
        raise ValueError(
            f"{where}: {algo.upper()} squashes its actions by tanh, so each value must be inside (-1, 1), got {values}"
        )


def init_action_mean(model: Any, values: list[float]) -> None:
    """Start a plain policy at the deterministic action ``values`` (env action units, [-1, 1]): its
    last layer's weights zeroed and its bias set to them (SAC: to their ``atanh``, as it squashes).

    A start, not a constraint: training moves every weight from there. Why: in flipper mode under
    ``flapping`` the thrust is ``(A f)^2 sin(theta)``; SB3's zero start (half amplitude and
    frequency, no bias) leaves a sixteenth of the thrust and a product to discover, and full
    flapping with zero bias starts where the bias alone steers the thrust (docs/training.md).
    """
    import torch

    head = model.policy.action_net if hasattr(model.policy, "action_net") else model.actor.mu
    target = torch.as_tensor(values, dtype=head.bias.dtype)
    with torch.no_grad():
        head.weight.zero_()
        head.bias.copy_(target if hasattr(model.policy, "action_net") else torch.atanh(target))


def zero_init_actor(model: Any) -> None:
    """Zero the policy's last layer so the residual starts at exactly zero (the expert's actions)."""
    import torch

    head = model.policy.action_net if hasattr(model.policy, "action_net") else model.actor.mu
    with torch.no_grad():
        head.weight.zero_()
        head.bias.zero_()


class Checkpointer:
    """SB3 callback: a checkpoint at the first rollout boundary ``freq`` or more steps after the last.

    A rollout boundary (the start of a rollout) comes after the previous rollout's training, so no
    collected-but-untrained steps are counted: a resumed run repeats the same updates.
    """

    def __new__(cls, run_dir: Path, freq: int, venv: Any, wall: Any) -> Any:
        from stable_baselines3.common.callbacks import BaseCallback

        class _Cb(BaseCallback):
            def _on_training_start(self) -> None:
                self._last = self.model.num_timesteps

            def _on_rollout_start(self) -> None:
                if self.model.num_timesteps - self._last >= freq:
                    self._last = self.model.num_timesteps
                    save_checkpoint(run_dir, self.model, venv, wall())

            def _on_step(self) -> bool:
                return True

        return _Cb()


#: A run folder's snapshots (``--snapshot-freq``): ``step_<n>.pt`` + ``step_<n>.json``, n the env steps.
SNAPSHOTS = "snapshots"


def snapshot_path(run_dir: Path, step: int) -> Path:
    """The weights file of the snapshot at env step ``step`` (its card beside it, ``.json``)."""
    return run_dir / SNAPSHOTS / f"step_{step:09d}.pt"


def write_snapshot(run_dir: Path, model: Any, card: dict[str, Any]) -> Path:
    """``model``'s policy now, with ``card`` (its model card), as a loadable snapshot; the card is
    written last, so every card has its weights."""
    from agents.weights import save_weights

    path = snapshot_path(run_dir, int(model.num_timesteps))
    path.parent.mkdir(exist_ok=True)
    save_weights(model.policy, path)
    _atomic(path.with_suffix(".json"), lambda tmp: Path(tmp).write_text(json.dumps(card, indent=1)))
    return path


def snapshot_step(path: Path) -> int | None:
    """The env step a snapshot file's name ``step_<ASCII digits>.pt`` (or ``.json``) gives, else None."""
    digits = path.stem.removeprefix("step_")
    ok = path.stem.startswith("step_") and path.suffix in (".pt", ".json") and digits.isascii() and digits.isdigit()
    return int(digits) if ok else None


def snapshot_steps(run_dir: Path) -> list[int]:
    """The env steps of ``run_dir``'s snapshots (files ``step_<digits>.pt``), sorted."""
    steps = (snapshot_step(p) for p in (run_dir / SNAPSHOTS).glob("step_*.pt"))
    return sorted(n for n in steps if n is not None)


def set_aside_snapshots(run_dir: Path, step: int) -> int:
    """A resumed run's snapshots after its checkpoint's ``step`` (the killed segment's, which the
    resumed run does not repeat bit for bit) moved to ``snapshots/abandoned/``, with a line on
    stderr; returns the last step kept (the spacing goes on from it)."""
    later = [n for n in snapshot_steps(run_dir) if n > step]
    if later:
        aside = run_dir / SNAPSHOTS / "abandoned"
        aside.mkdir(exist_ok=True)
        for n in later:
            for path in (snapshot_path(run_dir, n), snapshot_path(run_dir, n).with_suffix(".json")):
                if path.exists():
                    path.replace(aside / path.name)
        print(f"{run_dir}: snapshots of steps {later} were made after the checkpoint of step {step}, by the run "
              f"that stopped; moved to {aside}", file=sys.stderr)  # fmt: skip
    kept = [n for n in snapshot_steps(run_dir) if n <= step]
    return kept[-1] if kept else step


class Snapshotter:
    """SB3 callback: a snapshot (``write_snapshot``) at the first rollout boundary ``freq`` or more
    steps after the last (``last``: a resumed run's last snapshot kept), and at the start of a new
    run (step 0); each with the card ``card_of(steps, updates)``."""

    def __new__(cls, run_dir: Path, freq: int, card_of: Callable[[int, int], dict[str, Any]], last: int = 0) -> Any:
        from stable_baselines3.common.callbacks import BaseCallback

        class _Cb(BaseCallback):
            def _snap(self) -> None:
                self._last = self.model.num_timesteps
                card = card_of(self.model.num_timesteps, self.model._n_updates)
                write_snapshot(run_dir, self.model, card)

            def _on_training_start(self) -> None:
                self._last = last
                if self.model.num_timesteps == 0:
                    self._snap()

            def _on_rollout_start(self) -> None:
                if self.model.num_timesteps - self._last >= freq:
                    self._snap()

            def _on_step(self) -> bool:
                return True

        return _Cb()


def write_expert_reference(run_dir: Path, eval_env: Any) -> float:
    """The expert alone (a zero residual) on the evaluation episodes: the score to beat, in eval/expert.json."""
    from stable_baselines3.common.evaluation import evaluate_policy

    class _ZeroResidual:
        def predict(self, obs: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True) -> tuple:
            return np.zeros((len(obs), eval_env.action_space.shape[0]), dtype=np.float32), None

    returns, _ = evaluate_policy(
        _ZeroResidual(), eval_env, n_eval_episodes=2 * eval_env.num_envs, return_episode_rewards=True
    )
    mean = float(np.mean(returns))
    (run_dir / "eval").mkdir(exist_ok=True)
    _atomic(
        run_dir / "eval" / "expert.json",
        # SB3 types evaluate_policy's result as floats or lists whatever return_episode_rewards says: lists here
        lambda tmp: Path(tmp).write_text(json.dumps({"mean_return": mean, "returns": list(map(float, returns))})),  # type: ignore[arg-type]
    )
    print(f"expert alone on the evaluation episodes: mean return {mean:.3f}", file=sys.stderr)
    return mean


def obs_norm_stats(venv: Any) -> dict[str, Any] | None:
    """The observation statistics a VecNormalize applies now (``agents.policy.ObsNormalizer``'s arguments)."""
    if not getattr(venv, "norm_obs", False):
        return None
    rms = venv.obs_rms
    return {
        "mean": rms.mean.tolist(),
        "var": rms.var.tolist(),
        "clip": float(venv.clip_obs),
        "eps": float(venv.epsilon),
    }


def BestNormSaver(folder: Path, venv: Any) -> Any:
    """Callback for EvalCallback's new-best hook: the best model's weights, step and normalisation."""
    from stable_baselines3.common.callbacks import BaseCallback

    from agents.weights import save_weights

    class _Cb(BaseCallback):
        def _on_step(self) -> bool:
            state = {"timesteps": int(self.num_timesteps), "obs_norm": obs_norm_stats(venv)}
            folder.mkdir(parents=True, exist_ok=True)
            save_weights(self.model.policy, folder / "best_model.pt")
            _atomic(folder / "best_state.json", lambda tmp: Path(tmp).write_text(json.dumps(state)))
            return True

    return _Cb()


def _atomic(path: Path, save: Any) -> None:
    from ubvms_gym.io import atomic_save

    atomic_save(path, save)


def save_checkpoint(run_dir: Path, model: Any, venv: Any, wall_time_s: float = 0.0) -> Path:
    """One complete checkpoint folder, published by a rename (``agents.checkpoint.save_checkpoint``)."""
    from agents import checkpoint

    return checkpoint.save_checkpoint(run_dir, model, venv, wall_time_s)


def card_data(args: Args, cfg: dict[str, Any], venv: Any, wall: float, steps: int, updates: int = 0) -> dict[str, Any]:
    """The model card of a run's final model (``agents.cards.ModelCard``)."""
    from ubvms_gym.tasks import is_default

    data: dict[str, Any] = {
        "algo": args.algo,
        "env_id": cfg["env_id"],
        "env_kwargs": cfg["entry"].get("env_kwargs", {}),
        "expert": cfg["residual"]["expert"] if cfg["residual"] else None,
        "residual_scale": cfg["residual"]["residual_scale"] if cfg["residual"] else None,
        "seed": args.seed,
        "timesteps": int(steps),
        "wall_time_s": round(wall, 1),
        "command": cfg["command"],
        "train_suite": args.suite,
        "policy_kwargs": dict(cfg["entry"].get("policy_kwargs") or {}),
        "updates": int(updates),
    }
    if not is_default(suite_task(args.suite)):  # station cards stay as before the track task
        data["task"] = suite_task(args.suite)
    if cfg["entry"].get("action_init") is not None:
        data["action_init"] = list(cfg["entry"]["action_init"])
    if cfg["entry"].get("memory"):  # cards without memory stay as before it
        data["memory"] = dict(cfg["entry"]["memory"])
    if cfg["residual"]:
        data.update({k: cfg["residual"][k] for k in ("residual_compose", "observer_rate", "history")})
        on = cfg["residual"].get("residual_on", "action")
        if on != "action":  # action-mode cards as before
            data["residual_on"] = on
    stats = obs_norm_stats(venv)
    if stats:
        data["obs_norm"] = stats
    return data


def snapshot_card(
    args: Args, cfg: dict[str, Any], venv: Any, wall: Callable[[], float]
) -> Callable[[int, int], dict[str, Any]]:
    """``card(steps, updates)``: the card of the policy at that step (``card_data``, with the
    observation statistics of now and ``selected`` naming the snapshot)."""

    def card(steps: int, updates: int) -> dict[str, Any]:
        data = card_data(args, cfg, venv, wall(), steps, updates)
        data["selected"] = f"snapshot at step {steps} of {cfg['timesteps']}"
        return data

    return card


def suite_task(suite: str) -> str:
    """The task (``station``, ``track`` or ``intervention``) of a training suite's scenarios."""
    from ubvms_gym.sim import scenarios

    return str(scenarios.load(scenarios.suite(suite)[0]).get("task", "station"))


def resolve(args: Args) -> dict[str, Any]:
    from agents.cards import recurrent_error
    from agents.memory import memory_options

    env_id = ENV_IDS[(suite_task(args.suite), bool(args.residual))]
    path = args.hyperparams or HYPERPARAMS / f"{args.algo}.yml"
    entry = load_hyperparams(path, env_id)
    env_kwargs = dict(entry.get("env_kwargs", {}))
    residual = None
    if args.residual:
        on = env_kwargs.pop("residual_on", "action")
        residual = {
            "expert": args.residual,
            "residual_scale": env_kwargs.pop("residual_scale", 0.3),
            "iae_weight": env_kwargs.pop("iae_weight", 0.0),
            "residual_on": on,
            # Resolved here, so the config and the card name it: "allocate" in wrench mode unless told.
            "residual_compose": _compose(path, env_id, env_kwargs, on),
            "observer_rate": env_kwargs.pop("observer_rate", False),
            "history": env_kwargs.pop("history", 0),
        }
        yaml_expert = env_kwargs.pop("expert", None)
        if yaml_expert is not None and yaml_expert != args.residual:
            raise ValueError(
                f"{path}: {env_id}: env_kwargs.expert is {yaml_expert!r} but --residual is {args.residual!r}; make them agree"
            )
    entry["env_kwargs"] = env_kwargs
    check_action_init(path, env_id, entry, args.algo, residual is not None)
    if residual is not None and entry.get("memory"):
        raise ValueError(
            f"{path}: {env_id}: memory is a plain agent's; a residual has its own history (env_kwargs.history)"
        )
    why = recurrent_error(args.algo, args.residual, bool(memory_options(entry.get("memory"), "memory").active))
    if why:
        raise ValueError(f"{path}: {env_id}: {why}")
    return {
        "env_id": env_id,
        "hyperparams_file": str(path),
        "entry": entry,
        "residual": residual,
        **{key: value for key, (value, _) in resolved_counts(args, entry).items()},
        "args": {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(args).items()},
        "command": command_line(),
    }


def resolved_counts(args: Any, entry: dict[str, Any]) -> dict[str, tuple[int, str]]:
    """The run's ``timesteps``, ``n_envs``, ``eval_freq`` and ``checkpoint_freq`` as ``resolve`` derives them
    from ``args`` (``Args``, or a saved config's arguments) and the hyperparameter entry, each with where it
    came from (for messages). An argument that is None (0, but for ``eval_freq``) takes the default."""
    factor = suite_factor(args.suite)
    defaults = {
        "timesteps": (entry["n_timesteps"], f"entry.n_timesteps {entry['n_timesteps']}"),
        "n_envs": (entry["n_envs"] * factor, f"entry.n_envs {entry['n_envs']} x {factor} for suite {args.suite!r}"),
        "eval_freq": (DEFAULT_EVAL_FREQ, f"train.py's default {DEFAULT_EVAL_FREQ}"),
        "checkpoint_freq": (DEFAULT_CHECKPOINT_FREQ, f"train.py's default {DEFAULT_CHECKPOINT_FREQ}"),
    }
    counts = {}
    for key, (value, source) in defaults.items():
        given = getattr(args, key)
        taken = given is not None if key == "eval_freq" else bool(given)  # eval_freq 0: never evaluate
        if taken:
            counts[key] = (given, f"args.{key} {given}")
        else:
            counts[key] = (value, f"{source}, args.{key} being null")
    return counts


def _compose(path: Path, env_id: str, env_kwargs: dict[str, Any], residual_on: str = "action") -> str | None:
    """The entry's ``residual_compose`` (popped) resolved for its action mode (None with
    ``residual_on`` "heading", which composes nothing); errors name the file."""
    from agents.residual import resolve_compose

    compose = env_kwargs.pop("residual_compose", None)
    if residual_on == "heading":
        if compose is not None:
            raise ValueError(f"{path}: {env_id}: env_kwargs: {heading_compose_error(compose)}")
        return None
    try:
        return resolve_compose(compose, env_kwargs.get("action_mode", "flipper"))
    except ValueError as exc:
        raise ValueError(f"{path}: {env_id}: env_kwargs: {exc}") from None


def _saved_config_model() -> type:
    """The model of a run's ``config.yaml`` as ``resolve`` writes it (``args``: ``Args`` as text)."""
    from pydantic import Field

    from agents.residual import ResidualOptions
    from ubvms_gym.validation import Integer, Model, StrictBool

    Count0 = Annotated[Integer, Field(ge=0, description="an integer >= 0")]
    Count1 = Annotated[Integer, Field(ge=1, description="an integer >= 1")]

    class SavedArgs(Model):  # a key missing (a run of an earlier train.py) takes Args' default
        algo: AlgoName = "sac"
        residual: str | None = None
        timesteps: Count1 | None = None
        seed: Count0 = 0
        n_envs: Count1 | None = None
        out: str = "runs"
        resume: str | None = None
        hyperparams: str | None = None
        eval_freq: Count0 | None = None
        checkpoint_freq: Count1 | None = None
        snapshot_freq: Count1 | None = None
        threads: Count1 = 1
        progress: StrictBool = True
        suite: TrainSuite = "train"

    class SavedConfig(Model):
        env_id: Literal[tuple(ENV_IDS.values())]  # type: ignore[valid-type]  # built from the env-id table; pydantic reads it
        hyperparams_file: str
        entry: dict[str, Any]
        residual: ResidualOptions | None
        timesteps: Count1
        n_envs: Count1
        eval_freq: Count0
        checkpoint_freq: Count1
        args: SavedArgs
        command: str

    return SavedConfig


def check_saved(cfg: Any, path: Path) -> dict[str, Any]:
    """A run's saved config checked as train.py's command line and ``resolve`` check a new one (the
    arguments, the suite, the env id, the expert, the entry), and its resolved counts against those its
    arguments and entry give (``resolved_counts``); ValueError naming the file, the key and both values."""
    import baselines
    from ubvms_gym.validation import validated

    if isinstance(cfg, dict) and isinstance(cfg.get("residual"), dict):
        # A run begun before the residual options existed composed by clipping, and goes on so (residual_on: absent
        # means "action", the ResidualVecEnv default).
        for key, old in (("residual_compose", "clip"), ("observer_rate", False), ("history", 0)):
            cfg["residual"].setdefault(key, old)
    saved = validated(_saved_config_model(), cfg, str(path), what="a run's config")
    expert, suite = saved.args.residual, saved.args.suite
    if expert is not None and expert not in baselines.available():
        raise ValueError(f"{path}: args.residual {expert!r}: unknown baseline; valid: {baselines.available()}")
    if (saved.residual.expert if saved.residual else None) != expert:
        raise ValueError(f"{path}: residual.expert must be args.residual ({expert!r}), got {cfg['residual']!r}")
    env_id = ENV_IDS[(suite_task(suite), bool(expert))]
    if saved.env_id != env_id:
        raise ValueError(f"{path}: env_id must be {env_id!r} (args.suite {suite!r}), got {saved.env_id!r}")
    check_entry(cfg["entry"], env_id, f"{path}: entry")
    try:  # the entry's keywords are its algorithm's: args.algo edited ppo -> sac blamed the hyperparameter file
        sb3_kwargs(saved.args.algo, cfg["entry"], path)
    except ValueError as exc:
        why = str(exc).removeprefix(f"{path}: ")
        raise ValueError(
            f"{path}: entry (of {saved.hyperparams_file}) does not fit args.algo {saved.args.algo!r}: {why}; a resumed "
            "run continues its own algorithm (another algo is a new run)"
        ) from None
    for key, (want, source) in resolved_counts(saved.args, cfg["entry"]).items():
        if getattr(saved, key) != want:
            raise ValueError(
                f"{path}: {key} is {getattr(saved, key)} but the run's arguments resolve it to {want} ({source}); "
                f"a resumed run continues its own configuration: set {key} back to {want} (another {key} is a new run)"
            )
    return cfg


def check_out(out: Path) -> None:
    """``--out`` is a folder, or can be made one; else ValueError naming it (before any model)."""
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out}: is a file, not a folder")
    parent = next(p for p in (out, *out.absolute().parents) if p.exists())
    if not parent.is_dir():
        raise ValueError(f"--out {out}: {parent} is a file, not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ValueError(f"--out {out}: {parent} is not writable")


def _resumed(args: Args) -> tuple[Path, dict[str, Any], Args]:
    """The run folder, saved config (checked, ``check_saved``) and saved arguments that ``--resume`` continues."""
    run_dir = args.resume
    if run_dir is None:
        raise ValueError("_resumed: args.resume names no run folder")
    from ubvms_gym.io import read_yaml

    cfg = check_saved(read_yaml(run_dir / "config.yaml"), run_dir / "config.yaml")
    saved = cfg["args"]
    args = Args(
        **{
            **saved,
            "out": Path(saved["out"]),
            "resume": run_dir,
            "hyperparams": Path(cfg["hyperparams_file"]),
            "progress": args.progress,
            "threads": args.threads,
        }
    )
    return run_dir, cfg, args


class RunLock:
    """An exclusive, non-blocking ``fcntl.flock`` on a run folder's ``LOCK_FILE``, held until ``release``
    (or the process ends): two processes training in one folder (two ``--resume`` of a run) would
    delete each other's checkpoints. Where ``fcntl`` is missing (Windows) it locks nothing."""

    def __init__(self) -> None:
        self._fd: int | None = None

    def acquire(self, folder: Path, shown: str | None = None) -> None:
        """Lock ``folder`` (its ``LOCK_FILE`` made if missing; no folder, nothing to lock: its reader
        names it); ValueError naming ``shown`` (default ``folder``) if another process holds it."""
        try:
            import fcntl
        except ImportError:
            return
        if not folder.is_dir():
            return
        try:
            fd = os.open(folder / LOCK_FILE, os.O_RDWR | os.O_CREAT | getattr(os, "O_CLOEXEC", 0), 0o666)
        except OSError as exc:
            raise ValueError(f"{shown or folder}: cannot lock the run folder: {exc.strerror or exc}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            raise ValueError(
                f"{shown or folder}: run folder is in use by another process (it holds {LOCK_FILE}); "
                "wait for that run to end"
            ) from None
        self._fd = fd

    def release(self) -> None:
        """Unlock (closing the lock file); a no-op when nothing is held."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


def _new_run_dir(args: Args, cfg: dict[str, Any], name: str | None = None, lock: RunLock | None = None) -> Path:
    """A run folder with its config, made in a temporary folder and renamed to a name no run has.

    ``name``: the folder's name (default ``{algo}[_residual-{expert}]__s{seed}__{time}``); taken,
    it gets ``-2``, ``-3``, ... appended. ``lock``: acquired on the folder before it is published.
    """
    import tempfile

    from ubvms_gym.io import _umask, dump_yaml

    if name is None:
        name = f"{args.algo}{'_residual-' + args.residual if args.residual else ''}__s{args.seed}__{time.strftime('%Y%m%d-%H%M%S')}"
    args.out.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=args.out, prefix=f".{name}."))
    os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp makes the folder private; give it the usual mode
    (tmp / "command.txt").write_text(cfg["command"] + "\n")
    (tmp / "config.yaml").write_text(dump_yaml(cfg))
    if lock is not None:
        lock.acquire(tmp)
    for k in range(1, 1000):
        run_dir = args.out / (name if k == 1 else f"{name}-{k}")
        try:
            os.rename(tmp, run_dir)  # fails on a published (non-empty) run folder of the same name
            return run_dir
        except OSError:
            continue
    raise ValueError(f"{args.out}: 999 run folders named {name}*")


def _restore(run_dir: Path, model: Any, venv: Any, cfg: dict[str, Any], normalize: Any) -> float:
    """Load the run's checkpoint into the fresh ``model``; the wall time it had used (0 without one)."""
    from agents import checkpoint

    needs = ("vecnormalize.json",) * bool(normalize) + ("replay_buffer.npz",) * ALGOS[cfg["args"]["algo"]].off_policy
    found = checkpoint.read_checkpoint(run_dir, needs)
    if found is None:
        print(f"{run_dir}: no checkpoint yet; starting the run over at step 0", file=sys.stderr)
        return 0.0
    folder, progress = found
    checkpoint.restore(folder, model, venv, progress)
    print(f"resuming {run_dir} at step {model.num_timesteps} ({progress.updates} updates)", file=sys.stderr)
    return progress.wall_time_s


#: Called after each evaluation with (env steps so far, mean return); False stops the training.
OnEval = Callable[[int, float], bool]


def _eval_callback(
    run_dir: Path,
    args: Args,
    cfg: dict[str, Any],
    venv: Any,
    normalize: VecNormalizeKwargs | None,
    on_eval: OnEval | None = None,
) -> Any:
    from stable_baselines3.common.callbacks import BaseCallback, EvalCallback

    after = None
    if on_eval is not None:
        report: OnEval = on_eval

        class _AfterEval(BaseCallback):
            def _on_step(self) -> bool:
                # SB3 makes the EvalCallback the parent of its callback_after_eval
                parent = cast(EvalCallback, self.parent)
                return bool(report(int(self.model.num_timesteps), float(parent.last_mean_reward)))

        after = _AfterEval()

    eval_norm: VecNormalizeKwargs | None = None if normalize is None else {**normalize, "norm_reward": False}
    eval_env = make_vec_env(cfg["entry"]["env_kwargs"], cfg["residual"], suite_factor(args.suite),
                            args.seed + 10_000, eval_norm, suite=args.suite, fixed=True,
                            memory=cfg["entry"].get("memory"))  # fmt: skip
    if normalize:
        eval_env.training = False
    if cfg["residual"] and not args.resume:
        write_expert_reference(run_dir, eval_env)
    per_call = max(cfg["eval_freq"] // venv.num_envs, 1)
    on_best = BestNormSaver(run_dir / "best", venv)
    return EvalCallback(
        eval_env, n_eval_episodes=2 * eval_env.num_envs, eval_freq=per_call, log_path=str(run_dir / "eval"),
        best_model_save_path=str(run_dir / "best"), callback_on_new_best=on_best, deterministic=True, verbose=0,
        callback_after_eval=after,
    )  # fmt: skip


def _write_final(run_dir: Path, args: Args, cfg: dict[str, Any], model: Any, venv: Any, wall: float) -> None:
    """``model.pt`` + ``model.json`` (and ``model.zip``), and the best model's card if there is one."""
    from agents.weights import save_weights
    from ubvms_gym.io import read_json

    save_weights(model.policy, run_dir / "model.pt")
    _atomic(run_dir / "model.zip", lambda tmp: model.save(tmp))
    card = card_data(args, cfg, venv, wall, model.num_timesteps, model._n_updates)
    _atomic(run_dir / "model.json", lambda tmp: Path(tmp).write_text(json.dumps(card, indent=1)))
    best = run_dir / "best" / "best_state.json"
    if best.exists():
        # The best model on the train-suite evaluation, with the normalisation it was evaluated with.
        state = read_json(best, "the best model's best_state.json")
        best_card = {
            **card,
            **state,
            "updates": None,
            "selected": f"best train-suite evaluation, at step {state['timesteps']} of {card['timesteps']}",
        }
        _atomic(run_dir / "best" / "best_model.json", lambda tmp: Path(tmp).write_text(json.dumps(best_card, indent=1)))


def diverged(exc: ValueError, run_dir: Path, step: int, hyperparams: str) -> ValueError:
    """torch's refusal of a non-finite action distribution in ``model.learn`` (``exc``, whose message
    dumps the tensor) as a ValueError naming the run folder, the step and the likely keys."""
    first = str(exc).split("\n", 1)[0]
    return ValueError(
        f"{run_dir}: training diverged at step {step}: the policy's action distribution became non-finite "
        f"(torch: {first.removesuffix(':')}); likely too large a policy_kwargs.log_std_init or learning_rate "
        f"in {hyperparams}; the run folder keeps its last checkpoint, if any"
    )


class Interrupted(KeyboardInterrupt):
    """Ctrl-C (SIGINT) once the run folder exists: where the run was left, and how to go on."""

    def __init__(self, run_dir: Path, step: int, timesteps: int) -> None:
        super().__init__(run_dir, step, timesteps)
        self.run_dir, self.step, self.timesteps = run_dir, step, timesteps

    def message(self) -> str:
        """One line: the step reached, the checkpoint a resume continues from, and the command."""
        from ubvms_gym.io import read_json

        try:
            saved = read_json(self.run_dir / "checkpoints" / "progress.json")["num_timesteps"]
            kept = f"keeps its checkpoint of step {saved} (a resume redoes the steps after it)"
        except (ValueError, KeyError, TypeError):  # no checkpoint yet (or none readable: resume names it)
            kept = "has no checkpoint yet (a resume starts it over at step 0)"
        return (
            f"interrupted at step {self.step} of {self.timesteps}; {self.run_dir} {kept}; continue with: "
            f"python train.py --resume {self.run_dir}"
        )


def train(args: Args, *, run_name: str | None = None, on_eval: OnEval | None = None) -> Path:
    """Train (or resume) one run; returns its folder. Bad configuration raises before a folder exists.

    ``run_name``: the new run folder's name under ``args.out`` (``agents.sweep``: ``trial_<n>``).
    ``on_eval``: called after each train-suite evaluation (every ``eval_freq`` steps) with the step
    count and the mean return; returning False ends the training there (a pruned sweep trial), and
    the run is written as at its normal end.
    """
    lock = RunLock()
    try:
        if args.resume:
            lock.acquire(args.resume, f"--resume {args.resume}")
        return _train(args, lock, run_name, on_eval)
    finally:
        lock.release()


def _train(args: Args, lock: RunLock, run_name: str | None, on_eval: OnEval | None) -> Path:
    """``train``'s work, with ``lock`` held on a resumed run folder (and taken on a new one)."""
    import torch
    from stable_baselines3.common.callbacks import CallbackList

    from ubvms_gym.cli import check_int
    from ubvms_gym.sim import scenarios

    check_int("--threads", args.threads, 1, MAX_THREADS)
    torch.set_num_threads(args.threads)
    if not args.resume:
        check_out(args.out)
    run_dir, cfg, args = _resumed(args) if args.resume else (None, resolve(args), args)
    entry = cfg["entry"]
    kw = sb3_kwargs(args.algo, entry, Path(cfg["hyperparams_file"]))
    if not ALGOS[args.algo].off_policy:  # the run's own sub-envs (--n-envs, the suite's scenarios)
        envs = cfg["n_envs"] * len(scenarios.suite(args.suite))
        check_rollout(kw.get("n_steps", 2048), envs, f"n_steps ({cfg['hyperparams_file']}) x --n-envs/n_envs",
                      args.algo, kw)  # fmt: skip
    normalize = normalize_kwargs(entry)
    venv = make_vec_env(entry["env_kwargs"], cfg["residual"], cfg["n_envs"], args.seed, normalize, suite=args.suite,
                        memory=entry.get("memory"))  # fmt: skip
    policy = entry.get("policy", ALGOS[args.algo].sb3_policy)
    model = ALGOS[args.algo].cls()(policy, venv, seed=args.seed, device="cpu", verbose=0, **kw)
    if cfg["residual"]:
        zero_init_actor(model)
    elif entry.get("action_init") is not None:
        init_action_mean(model, entry["action_init"])
    if run_dir is None:
        run_dir = _new_run_dir(args, cfg, run_name, lock)
        wall_before = 0.0
    else:
        wall_before = _restore(run_dir, model, venv, cfg, normalize)
    last_snapshot = set_aside_snapshots(run_dir, model.num_timesteps) if args.snapshot_freq else 0
    model.tensorboard_log = str(run_dir / "tb")
    start = time.time()

    def wall() -> float:
        return wall_before + time.time() - start

    try:
        callbacks = [Checkpointer(run_dir, cfg["checkpoint_freq"], venv, wall)]
        card_of = snapshot_card(args, cfg, venv, wall)
        if args.snapshot_freq:
            callbacks.append(Snapshotter(run_dir, args.snapshot_freq, card_of, last_snapshot))
        if cfg["eval_freq"]:
            callbacks.append(_eval_callback(run_dir, args, cfg, venv, normalize, on_eval))
        remaining = cfg["timesteps"] - model.num_timesteps
        if remaining > 0:
            try:
                model.learn(
                    remaining,
                    callback=CallbackList(callbacks),
                    reset_num_timesteps=model.num_timesteps == 0,
                    progress_bar=args.progress,
                    tb_log_name="run",
                )
            except ValueError as exc:
                if not str(exc).startswith("Expected parameter"):  # not torch.distributions' argument check
                    raise
                raise diverged(exc, run_dir, model.num_timesteps, cfg["hyperparams_file"]) from None
        save_checkpoint(run_dir, model, venv, wall())
        _write_final(run_dir, args, cfg, model, venv, wall())
        if args.snapshot_freq:  # the final policy is the curve's last point
            write_snapshot(run_dir, model, card_of(model.num_timesteps, model._n_updates))
    except KeyboardInterrupt:
        raise Interrupted(run_dir, model.num_timesteps, cfg["timesteps"]) from None
    print(f"{run_dir}: {model.num_timesteps} steps, {model._n_updates} updates, {wall():.0f} s", file=sys.stderr)
    return run_dir
