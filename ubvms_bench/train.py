"""Train PPO or SAC (optionally residual on a baseline) on the train suite of UBVMS-Station-v0
(or on ``--suite track_train``, of UBVMS-Track-v0).

    python train.py --algo sac --residual dobc_antsmc --timesteps 100000 --seed 0 --out runs
    python train.py --algo ppo --residual dobc_mpc --suite track_train --hyperparams agents/hyperparams/ppo_track.yml
    python train.py --resume runs/sac_residual-dobc_antsmc__s0__20261213-201500

Hyperparameters come from ``agents/hyperparams/{algo}.yml`` keyed by env id (RL Zoo layout).
Each run folder keeps ``config.yaml`` (resolved), ``command.txt``, ``model.pt`` + ``model.json``
(the final agent's weights, which run no code when loaded, and its card) and ``model.zip`` (the same
model for SB3's own tools), ``checkpoints/`` (the last complete checkpoint, ``agents.checkpoint``;
``--resume`` continues from it, step and update counts included), TensorBoard logs in ``tb/``,
evaluations on the train suite in ``eval/`` and, with ``--snapshot-freq N``, the policy every N
steps in ``snapshots/`` (each loadable; ``ubvms-snapshots RUN`` scores them). A run folder is
created only once its configuration has been checked and the model built, under a name no other
run has.
"""

from __future__ import annotations

import os
import sys
import time  # noqa: F401  (agents.training names run folders by this clock; tests stop it through train.time)
from dataclasses import fields
from typing import Any, NoReturn

from agents.commands import empty_path_flag

# The training core lives in agents.training (agents.sweep trains through it too).
from agents.training import MAX_ENVS_PER_SCENARIO, MAX_THREADS, Args, Interrupted, _residual_flag_alone, train
from ubvms_gym.cli import exits_on_write_failure

#: The training core's names this module used to re-export (``train.load_hyperparams``, ...): still
#: importable from here, with a DeprecationWarning, until 0.3; import them from ``agents.training``.
_TRAINING_NAMES = frozenset(
    ("DEFAULT_CHECKPOINT_FREQ", "DEFAULT_EVAL_FREQ", "DEFAULT_EXPERT", "HYPERPARAMS", "META_KEYS", "POLICIES",
     "RESIDUAL_ID", "SET_BY_TRAIN", "STATION_ID", "BestNormSaver", "Checkpointer", "_new_run_dir", "card_data",
     "load_hyperparams", "make_vec_env", "normalize_kwargs", "obs_norm_stats", "resolve", "save_checkpoint",
     "sb3_kwargs", "write_expert_reference", "zero_init_actor")
)  # fmt: skip


def __getattr__(name: str) -> Any:
    if name not in _TRAINING_NAMES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    import warnings

    from agents import training

    warnings.warn(
        f"train.{name} moved to agents.training.{name}; import it from there", DeprecationWarning, stacklevel=2
    )
    return getattr(training, name)


#: train.py's exit status after Ctrl-C (SIGINT): 128 + 2, as a shell reports a process SIGINT ended.
INTERRUPTED = 130


def _error(message: str) -> NoReturn:
    """Exit as argparse does on a bad command line: the message on stderr, status 2."""
    print(f"train.py: error: {message}", file=sys.stderr)
    raise SystemExit(2)


def parse_args(argv: list[str] | None = None) -> Args:
    """``Args`` from the command line (through tyro: flags, types and help from the dataclass)."""
    import tyro

    argv = _residual_flag_alone(list(sys.argv[1:] if argv is None else argv))
    empty = empty_path_flag(argv)
    if empty:
        _error(f"{empty} '': names no file or folder (it would mean the current folder); give a path")
    args = tyro.cli(Args, args=argv, prog="train.py", description=__doc__)
    for name in ("timesteps", "n_envs", "eval_freq", "checkpoint_freq", "snapshot_freq"):
        value = getattr(args, name)
        if value is not None and value < (0 if name == "eval_freq" else 1):
            want = ">= 0 (0: never evaluate)" if name == "eval_freq" else "positive"  # 0 is taken: no evaluation
            _error(f"--{name.replace('_', '-')} must be {want}, got {value}")
    if args.threads < 1:
        _error(f"--threads must be >= 1, got {args.threads}")
    if args.threads > MAX_THREADS:
        _error(f"--threads must be at most {MAX_THREADS}, got {args.threads}")
    if not 0 <= args.seed < 2**32:  # SB3's and NumPy's seed range
        _error(f"--seed must be an integer in [0, 2**32 - 1], got {args.seed}")
    if args.n_envs is not None and args.n_envs > MAX_ENVS_PER_SCENARIO:
        _error(f"--n-envs must be at most {MAX_ENVS_PER_SCENARIO} (sub-envs per train scenario), got {args.n_envs}")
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


@exits_on_write_failure("train.py")
def main(argv: list[str] | None = None) -> int:
    """``train.py``'s command line: a bad configuration exits 2 with its message, before any run folder;
    Ctrl-C exits ``INTERRUPTED`` (130) with one line saying where the run was left and how to resume it."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    args = parse_args(argv)
    try:
        train(args)
    except ValueError as exc:
        _error(str(exc))
    except Interrupted as stop:
        print(f"train.py: {stop.message()}", file=sys.stderr)
        return INTERRUPTED
    except KeyboardInterrupt:  # before the run folder was made (or, resuming, before it was touched)
        left = f"{args.resume} is as it was; continue with: python train.py --resume {args.resume}"
        left = left if args.resume else "no run folder was made"
        print(f"train.py: interrupted before training began; {left}", file=sys.stderr)
        return INTERRUPTED
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
