"""Train PPO or SAC (optionally residual on a baseline) on the train suite of UBVMS-Station-v0.

    python train.py --algo sac --residual dobc_antsmc --timesteps 100000 --seed 0 --out runs
    python train.py --resume runs/sac_residual-dobc_antsmc__s0__20261213-201500

Hyperparameters come from ``agents/hyperparams/{algo}.yml`` keyed by env id (RL Zoo layout).
Each run folder keeps ``config.yaml`` (resolved), ``command.txt``, ``model.zip`` + ``model.json``
(the final agent and its card), ``checkpoints/`` (atomic; ``--resume`` continues from the last one,
step count included), TensorBoard logs in ``tb/`` and evaluations on the train suite in ``eval/``.
"""

from __future__ import annotations

import json
import os
import shlex
import sys
import time
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Annotated, Any, Literal, NoReturn

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parent
HYPERPARAMS = ROOT / "agents" / "hyperparams"
STATION_ID = "UBVMS-Station-v0"
RESIDUAL_ID = "UBVMS-StationResidual-v0"
#: Keys of a hyperparameter entry that are not SB3 constructor arguments.
META_KEYS = {"n_timesteps", "policy", "n_envs", "env_kwargs", "normalize"}
DEFAULT_EVAL_FREQ = 50_000
DEFAULT_CHECKPOINT_FREQ = 20_000
ACTIVATIONS = ("tanh", "relu", "elu", "leaky_relu")
DEFAULT_EXPERT = "dobc_antsmc"
#: How SB3's annotations are checked: classes (ActionNoise, buffers) only by isinstance.
_SB3_TYPES = {"arbitrary_types_allowed": True}


@dataclass
class Args:
    """Train PPO or SAC (optionally residual on a baseline) on the train suite of UBVMS-Station-v0."""

    algo: Literal["ppo", "sac"] = "sac"
    """ppo or sac"""
    residual: str | None = None
    """train a residual on this baseline (flag alone: dobc_antsmc)"""
    timesteps: int | None = None
    """total env steps (default: the YAML's n_timesteps)"""
    seed: int = 0
    """seed of the model and the training envs"""
    n_envs: int | None = None
    """sub-envs per train scenario (default: the YAML's n_envs)"""
    out: Path = Path("runs")
    """folder in which the run folder is created"""
    resume: Path | None = None
    """run folder to continue from its last checkpoint"""
    hyperparams: Path | None = None
    """YAML file (default agents/hyperparams/{algo}.yml)"""
    eval_freq: int | None = None
    """evaluate on the train suite every N steps (0: never)"""
    checkpoint_freq: int | None = None
    """checkpoint every N steps"""
    threads: int = 1
    """torch threads"""
    progress: bool = True
    """show a progress bar (--no-progress to hide)"""


def _error(message: str) -> NoReturn:
    """Exit as argparse does on a bad command line: the message on stderr, status 2."""
    print(f"train.py: error: {message}", file=sys.stderr)
    raise SystemExit(2)


def _residual_flag_alone(argv: list[str]) -> list[str]:
    """``--residual`` without a value means ``--residual dobc_antsmc`` (argparse's ``nargs="?"``)."""
    out: list[str] = []
    for i, arg in enumerate(argv):
        out.append(arg)
        if arg == "--residual" and (i + 1 == len(argv) or argv[i + 1].startswith("-")):
            out.append(DEFAULT_EXPERT)
    return out


def parse_args(argv: list[str] | None = None) -> Args:
    """``Args`` from the command line (through tyro: flags, types and help from the dataclass)."""
    import tyro

    argv = _residual_flag_alone(list(sys.argv[1:] if argv is None else argv))
    args = tyro.cli(Args, args=argv, prog="train.py", description=__doc__)
    for name in ("timesteps", "n_envs", "eval_freq", "checkpoint_freq"):
        value = getattr(args, name)
        if value is not None and value < (0 if name == "eval_freq" else 1):
            _error(f"--{name.replace('_', '-')} must be positive, got {value}")
    if args.threads < 1:
        _error(f"--threads must be >= 1, got {args.threads}")
    if args.resume is not None:
        # A resumed run continues its own resolved config; other flags would be silently ignored.
        defaults = Args()
        given = [
            f.name
            for f in fields(Args)
            if f.name not in ("resume", "progress", "threads") and getattr(args, f.name) != getattr(defaults, f.name)
        ]
        if given:
            _error(
                f"--resume continues the run's saved config; drop {', '.join('--' + g.replace('_', '-') for g in given)}"
            )
        if not (args.resume / "config.yaml").exists():
            _error(f"--resume {args.resume}: not a run folder (no config.yaml)")
    if args.residual is not None:
        import baselines

        if args.residual not in baselines.available():
            _error(f"--residual {args.residual!r}: unknown baseline; valid: {baselines.available()}")
    return args


def _entry_models() -> tuple[type, type, type]:
    """The models of a hyperparameter entry and of its ``env_kwargs`` (station, residual)."""
    from pydantic import ConfigDict, Discriminator, Field, Tag

    from agents.residual import ResidualOptions
    from ubvms_gym.sim.spec import TaskSpec
    from ubvms_gym.validation import Integer, Model, StrictBool

    class Normalize(Model):
        norm_obs: StrictBool = True
        norm_reward: StrictBool = False
        unknown_keys = "must be true, false or a mapping of {valid} to booleans; unknown key(s) {keys}"

    _Count = Annotated[Integer, Field(ge=1, description="an integer >= 1")]

    class Entry(Model):
        """An RL Zoo entry: these keys, and SB3 constructor keywords (checked by ``sb3_kwargs``)."""

        model_config = ConfigDict(extra="allow", frozen=True)
        n_timesteps: _Count
        n_envs: _Count  # per train scenario
        policy: Annotated[str, Field(description="a policy name")] = "MlpPolicy"
        normalize: Annotated[
            Annotated[StrictBool, Tag("bool")] | Annotated[Normalize, Tag("mapping")],
            Discriminator(lambda v: "bool" if isinstance(v, bool) else "mapping"),
            Field(description="true, false or a mapping of ['norm_obs', 'norm_reward'] to booleans"),
        ] = False
        env_kwargs: Annotated[dict[str, Any], Field(description="a mapping")] = {}

    class EnvKwargs(TaskSpec):
        max_episode_steps: _Count | None = None

    class ResidualEnvKwargs(EnvKwargs, ResidualOptions):
        pass

    return Entry, EnvKwargs, ResidualEnvKwargs


def load_hyperparams(path: Path, env_id: str) -> dict[str, Any]:
    """The YAML entry for ``env_id``; errors name the file, the key and the reason."""
    from ubvms_gym.validation import validated

    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ValueError(f"{path}: not valid YAML: {exc}") from exc
    if not isinstance(data, dict) or env_id not in data:
        raise ValueError(
            f"{path}: no entry for env id {env_id!r}; has {sorted(data, key=str) if isinstance(data, dict) else data!r}"
        )
    entry_model, station, residual = _entry_models()
    validated(entry_model, data[env_id], f"{path}: {env_id}", what="the entry")
    entry = dict(data[env_id])
    where = f"{path}: {env_id}: env_kwargs"
    validated(residual if env_id == RESIDUAL_ID else station, entry.get("env_kwargs", {}), where)
    return entry


#: SB3 constructor arguments that train.py sets itself.
SET_BY_TRAIN = ("seed", "device", "tensorboard_log", "verbose")


def sb3_kwargs(algo: str, entry: dict[str, Any], path: Path) -> dict[str, Any]:
    """Constructor keywords from the entry; unknown or mistyped ones are rejected with the file and key."""
    import inspect

    import torch
    from pydantic import TypeAdapter, ValidationError
    from stable_baselines3 import PPO, SAC

    cls = {"ppo": PPO, "sac": SAC}[algo]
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
            raise ValueError(f"{path}: {algo} hyperparameter {key!r} must be of type {hint}, got {value!r}") from None
    pk = dict(kw.get("policy_kwargs") or {})
    if "activation_fn" in pk:
        name = pk["activation_fn"]
        if name not in ACTIVATIONS:
            raise ValueError(f"{path}: policy_kwargs.activation_fn {name!r} not one of {list(ACTIVATIONS)}")
        pk["activation_fn"] = {
            "tanh": torch.nn.Tanh,
            "relu": torch.nn.ReLU,
            "elu": torch.nn.ELU,
            "leaky_relu": torch.nn.LeakyReLU,
        }[name]
    if pk:
        kw["policy_kwargs"] = pk
    return kw


def make_vec_env(
    env_kwargs: dict[str, Any],
    residual: dict[str, Any] | None,
    n_per_scenario: int,
    seed: int,
    normalize: dict[str, bool] | None,
    suite: str = "train",
    fixed: bool = False,
) -> Any:
    """The train suite as one SB3 VecEnv (plus residual and VecMonitor/VecNormalize wrappers).

    ``fixed``: reseed on every reset (evaluation: every evaluation sees the same episodes).
    """
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from agents.residual import ResidualVecEnv
    from ubvms_gym.envs.sb3 import SuiteVecEnv
    from ubvms_gym.sim import scenarios

    venv = SuiteVecEnv(scenarios.suite(suite), n_per_scenario, fixed_seed=seed if fixed else None, **env_kwargs)
    venv.seed(seed)
    if residual:
        venv = ResidualVecEnv(venv, venv.config, **residual)
    venv = VecMonitor(venv)
    if normalize:
        venv = VecNormalize(venv, clip_obs=10.0, **normalize)
    return venv


def normalize_kwargs(entry: dict[str, Any]) -> dict[str, bool] | None:
    """VecNormalize switches from the entry's ``normalize`` (true: observations only), or None."""
    norm = entry.get("normalize", False)
    if norm is True:
        return {"norm_obs": True, "norm_reward": False}
    return {"norm_obs": True, "norm_reward": False, **norm} if isinstance(norm, dict) and any(norm.values()) else None


def zero_init_actor(model: Any) -> None:
    """Zero the policy's last layer so the residual starts at exactly zero (the expert's actions)."""
    import torch

    head = model.policy.action_net if hasattr(model.policy, "action_net") else model.actor.mu
    with torch.no_grad():
        head.weight.zero_()
        head.bias.zero_()


class Checkpointer:
    """SB3 callback: every ``freq`` steps write the model (and SAC's replay buffer) atomically."""

    def __new__(cls, run_dir: Path, freq: int, venv: Any) -> Any:
        from stable_baselines3.common.callbacks import BaseCallback

        class _Cb(BaseCallback):
            def _on_step(self) -> bool:
                if self.num_timesteps - getattr(self, "_last", 0) >= freq:
                    self._last = self.num_timesteps
                    save_checkpoint(run_dir, self.model, venv)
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
        lambda tmp: Path(tmp).write_text(json.dumps({"mean_return": mean, "returns": list(map(float, returns))})),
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
    """Callback for EvalCallback's new-best hook: record the step and normalisation of the best model."""
    from stable_baselines3.common.callbacks import BaseCallback

    class _Cb(BaseCallback):
        def _on_step(self) -> bool:
            state = {"timesteps": int(self.num_timesteps), "obs_norm": obs_norm_stats(venv)}
            folder.mkdir(parents=True, exist_ok=True)
            _atomic(folder / "best_state.json", lambda tmp: Path(tmp).write_text(json.dumps(state)))
            return True

    return _Cb()


def _atomic(path: Path, save: Any) -> None:
    from ubvms_gym.io import atomic_save

    atomic_save(path, save)


def save_checkpoint(run_dir: Path, model: Any, venv: Any) -> None:
    ck = run_dir / "checkpoints"
    ck.mkdir(exist_ok=True)
    if hasattr(model, "replay_buffer"):
        _atomic(ck / "replay_buffer.pkl", lambda tmp: model.save_replay_buffer(tmp))
    if hasattr(venv, "obs_rms"):
        _atomic(ck / "vecnormalize.pkl", lambda tmp: venv.save(tmp))
    _atomic(ck / "last.zip", lambda tmp: model.save(tmp))  # last: its presence means the set is complete
    _atomic(
        ck / "progress.json", lambda tmp: Path(tmp).write_text(json.dumps({"num_timesteps": int(model.num_timesteps)}))
    )


def card_data(args: Args, cfg: dict[str, Any], venv: Any, wall: float, steps: int) -> dict[str, Any]:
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
        "train_suite": "train",
    }
    stats = obs_norm_stats(venv)
    if stats:
        data["obs_norm"] = stats
    return data


def resolve(args: Args) -> dict[str, Any]:
    env_id = RESIDUAL_ID if args.residual else STATION_ID
    path = args.hyperparams or HYPERPARAMS / f"{args.algo}.yml"
    entry = load_hyperparams(path, env_id)
    env_kwargs = dict(entry.get("env_kwargs", {}))
    residual = None
    if args.residual:
        residual = {
            "expert": args.residual,
            "residual_scale": env_kwargs.pop("residual_scale", 0.3),
            "iae_weight": env_kwargs.pop("iae_weight", 0.0),
        }
        yaml_expert = env_kwargs.pop("expert", None)
        if yaml_expert is not None and yaml_expert != args.residual:
            raise ValueError(
                f"{path}: {env_id}: env_kwargs.expert is {yaml_expert!r} but --residual is {args.residual!r}; make them agree"
            )
    entry["env_kwargs"] = env_kwargs
    return {
        "env_id": env_id,
        "hyperparams_file": str(path),
        "entry": entry,
        "residual": residual,
        "timesteps": args.timesteps or entry["n_timesteps"],
        "n_envs": args.n_envs or entry["n_envs"],
        "eval_freq": DEFAULT_EVAL_FREQ if args.eval_freq is None else args.eval_freq,
        "checkpoint_freq": args.checkpoint_freq or DEFAULT_CHECKPOINT_FREQ,
        "args": {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(args).items()},
        "command": " ".join(shlex.quote(a) for a in [sys.executable, *sys.argv]),
    }


def train(args: Args) -> Path:
    import torch
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.callbacks import CallbackList, EvalCallback
    from stable_baselines3.common.vec_env import VecNormalize

    torch.set_num_threads(args.threads)
    if args.resume:
        run_dir = args.resume
        cfg = yaml.safe_load((run_dir / "config.yaml").read_text())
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
        if not (run_dir / "checkpoints" / "last.zip").exists():
            raise SystemExit(f"{run_dir}: no checkpoint to resume from (checkpoints/last.zip)")
    else:
        cfg = resolve(args)
        name = f"{args.algo}{'_residual-' + args.residual if args.residual else ''}__s{args.seed}__{time.strftime('%Y%m%d-%H%M%S')}"
        run_dir = args.out / name
        run_dir.mkdir(parents=True, exist_ok=False)
        (run_dir / "config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False))
        (run_dir / "command.txt").write_text(cfg["command"] + "\n")
    cls = {"ppo": PPO, "sac": SAC}[args.algo]
    entry = cfg["entry"]
    kw = sb3_kwargs(args.algo, entry, Path(cfg["hyperparams_file"]))
    normalize = normalize_kwargs(entry)
    venv = make_vec_env(entry["env_kwargs"], cfg["residual"], cfg["n_envs"], args.seed, normalize)
    ck = run_dir / "checkpoints"
    if args.resume:
        if normalize:
            venv = VecNormalize.load(str(ck / "vecnormalize.pkl"), venv.venv)
        model = cls.load(str(ck / "last.zip"), env=venv, device="cpu", tensorboard_log=str(run_dir / "tb"))
        if (ck / "replay_buffer.pkl").exists() and hasattr(model, "load_replay_buffer"):
            model.load_replay_buffer(str(ck / "replay_buffer.pkl"))
        print(f"resuming {run_dir} at step {model.num_timesteps}", file=sys.stderr)
    else:
        model = cls(
            entry.get("policy", "MlpPolicy"),
            venv,
            seed=args.seed,
            device="cpu",
            tensorboard_log=str(run_dir / "tb"),
            verbose=0,
            **kw,
        )
        if cfg["residual"]:
            zero_init_actor(model)
    callbacks = [Checkpointer(run_dir, cfg["checkpoint_freq"], venv)]
    if cfg["eval_freq"]:
        eval_norm = None if normalize is None else {**normalize, "norm_reward": False}
        eval_env = make_vec_env(entry["env_kwargs"], cfg["residual"], 1, args.seed + 10_000, eval_norm, fixed=True)
        if normalize:
            eval_env.training = False
        if cfg["residual"] and not args.resume:
            write_expert_reference(run_dir, eval_env)
        per_call = max(cfg["eval_freq"] // venv.num_envs, 1)
        on_best = BestNormSaver(run_dir / "best", venv)
        callbacks.append(
            EvalCallback(
                eval_env, n_eval_episodes=2 * eval_env.num_envs, eval_freq=per_call, log_path=str(run_dir / "eval"),
                best_model_save_path=str(run_dir / "best"), callback_on_new_best=on_best, deterministic=True, verbose=0,
            )
        )  # fmt: skip
    remaining = cfg["timesteps"] - model.num_timesteps
    start = time.time()
    wall_before = (
        float(json.loads((run_dir / "wall.json").read_text())["wall_time_s"])
        if (run_dir / "wall.json").exists()
        else 0.0
    )
    if remaining > 0:
        model.learn(
            remaining,
            callback=CallbackList(callbacks),
            reset_num_timesteps=not args.resume,
            progress_bar=args.progress,
            tb_log_name="run",
        )
    save_checkpoint(run_dir, model, venv)
    wall = wall_before + time.time() - start
    _atomic(run_dir / "wall.json", lambda tmp: Path(tmp).write_text(json.dumps({"wall_time_s": wall})))
    _atomic(run_dir / "model.zip", lambda tmp: model.save(tmp))
    card = card_data(args, cfg, venv, wall, model.num_timesteps)
    _atomic(run_dir / "model.json", lambda tmp: Path(tmp).write_text(json.dumps(card, indent=1)))
    best = run_dir / "best" / "best_state.json"
    if best.exists():
        # The best model on the train-suite evaluation, with the normalisation it was evaluated with.
        state = json.loads(best.read_text())
        best_card = {
            **card,
            **state,
            "selected": f"best train-suite evaluation, at step {state['timesteps']} of {card['timesteps']}",
        }
        _atomic(run_dir / "best" / "best_model.json", lambda tmp: Path(tmp).write_text(json.dumps(best_card, indent=1)))
    print(f"{run_dir}: {model.num_timesteps} steps, {wall:.0f} s", file=sys.stderr)
    return run_dir


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    train(parse_args(argv))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
