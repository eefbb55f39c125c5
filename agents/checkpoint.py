"""Training checkpoints as a unit, written and read without pickle.

A checkpoint is one folder ``RUN/checkpoints.d/<step>/``, made complete under a temporary name
and published by one rename; ``RUN/checkpoints`` is a symbolic link to the newest one, swapped by
one more rename, so a reader (``--resume``) only ever sees a complete checkpoint. Its parts:

- ``policy.pt``: the policy's and optimisers' ``state_dict``s and SAC's entropy coefficient
  (``torch.load(weights_only=True)``);
- ``vecnormalize.json``: the running normaliser statistics (when the run normalises);
- ``replay_buffer.npz``: SAC's replay buffer (``np.load(allow_pickle=False)``);
- ``last.zip``: the SB3 model, for SB3's own tools only (``--resume`` never reads it);
- ``progress.json``, last: steps, gradient updates, wall time so far and the step of every part.

Every part records the step count; ``read_checkpoint`` refuses a set whose parts disagree.
Checkpoints fall on rollout boundaries (after the rollout's training), for PPO and SAC alike.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from pydantic import Field

from ubvms_gym.io import KILL_AFTER_ENV, _umask, check_archive, cut, kill_point, open_regular, read_json, short, writing
from ubvms_gym.validation import Integer, Model, Number, validated

LINK = "checkpoints"
STORE = "checkpoints.d"
#: Test hook (``ubvms_gym.io``'s): ``"<boundary>:<n>"`` SIGKILLs the process at that boundary of
#: its n-th checkpoint.
KILL_ENV = KILL_AFTER_ENV
BOUNDARIES = ("policy.pt", "vecnormalize.json", "replay_buffer.npz", "last.zip", "progress.json", "folder", "link")
_BUFFER_ARRAYS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")
_Steps = Annotated[Integer, Field(ge=0)]
_SAVED = [0]  # checkpoints written by this process (for the test hook)


class Progress(Model):
    """``progress.json`` of a checkpoint."""

    num_timesteps: _Steps
    updates: _Steps
    wall_time_s: Annotated[Number, Field(ge=0.0)]
    parts: dict[str, _Steps]


def _boundary(name: str, count: int) -> None:
    """SIGKILL this process here if the test hook names this boundary of this checkpoint."""
    kill_point(f"{name}:{count}")


def _norm_state(venv: Any, steps: int) -> dict[str, Any]:
    def rms(r: Any) -> dict[str, Any]:
        return {"mean": np.asarray(r.mean).tolist(), "var": np.asarray(r.var).tolist(), "count": float(r.count)}

    return {
        "num_timesteps": steps,
        "obs_rms": rms(venv.obs_rms),
        "ret_rms": rms(venv.ret_rms),
        "returns": venv.returns.tolist(),
    }


def _write_parts(tmp: Path, model: Any, venv: Any, count: int) -> dict[str, int]:
    import torch

    steps = int(model.num_timesteps)
    names, variables = model._get_torch_save_params()
    params = {"num_timesteps": steps, "parameters": model.get_parameters()}
    params["variables"] = {n: getattr(model, n).detach().clone() for n in variables}
    torch.save(params, tmp / "policy.pt")
    _boundary("policy.pt", count)
    parts = {"policy.pt": steps}
    if hasattr(venv, "obs_rms"):
        (tmp / "vecnormalize.json").write_text(json.dumps(_norm_state(venv, steps)))
        parts["vecnormalize.json"] = steps
        _boundary("vecnormalize.json", count)
    if hasattr(model, "replay_buffer"):
        buf = model.replay_buffer
        arrays = {k: getattr(buf, k) for k in _BUFFER_ARRAYS if getattr(buf, k, None) is not None}
        np.savez(tmp / "replay_buffer.npz", num_timesteps=steps, pos=buf.pos, full=buf.full, **arrays)
        parts["replay_buffer.npz"] = steps
        _boundary("replay_buffer.npz", count)
    model.save(tmp / "last.zip")
    _boundary("last.zip", count)
    return parts


def save_checkpoint(run_dir: Path, model: Any, venv: Any, wall_time_s: float) -> Path:
    """Write one complete checkpoint of ``model`` (and ``venv``'s normaliser) and publish it."""
    store = run_dir / STORE
    store.mkdir(exist_ok=True)
    final = store / f"{int(model.num_timesteps):012d}"
    link = run_dir / LINK
    if final.exists():
        if link.is_symlink() and os.path.realpath(link) == os.path.realpath(final):
            # Published already at this step (a final save right after a boundary one, or a run
            # killed after the link's swap, which left one checkpoint too many).
            _prune(store, final)
            return final
        shutil.rmtree(final)  # a killed run's folder the link never reached: written again from this model
    _SAVED[0] += 1
    count = _SAVED[0]
    tmp = Path(tempfile.mkdtemp(dir=store, prefix=".tmp-"))
    os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp makes the folder private; give it the usual mode
    try:
        with writing(final, tmp / "policy.pt"):  # a full disk: WriteFailed; the last checkpoint stays published
            parts = _write_parts(tmp, model, venv, count)
            progress: dict[str, Any] = {"num_timesteps": int(model.num_timesteps), "updates": int(model._n_updates)}
            progress.update(wall_time_s=float(wall_time_s), parts=parts)
            (tmp / "progress.json").write_text(json.dumps(progress))
            _boundary("progress.json", count)
            os.rename(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    _boundary("folder", count)
    link_tmp = run_dir / f".{LINK}.tmp"
    link_tmp.unlink(missing_ok=True)
    os.symlink(Path(STORE) / final.name, link_tmp)
    os.replace(link_tmp, link)
    _boundary("link", count)
    _prune(store, final)
    return final


def _prune(store: Path, final: Path) -> None:
    """Remove every checkpoint but the published ``final`` and the newest two, and unpublished temporary folders."""
    keep = {final.name, *sorted(p.name for p in store.iterdir() if not p.name.startswith("."))[-2:]}
    for p in store.iterdir():
        if p.name not in keep:
            shutil.rmtree(p, ignore_errors=True)


def _published(run_dir: Path, link: Path) -> Path:
    """The folder ``link`` points to; ValueError if it loops or leaves ``RUN/checkpoints.d``."""
    try:
        folder = link.resolve(strict=True)
    except (OSError, RuntimeError) as exc:  # RuntimeError: Python 3.11's "Symlink loop"
        raise ValueError(f"{link}: a link to no checkpoint ({exc})") from None
    if folder.parent != (run_dir / STORE).resolve():
        raise ValueError(f"{link}: points to {folder}, not to a folder of {run_dir / STORE}")
    return folder


def _non_finite(data: Any, prefix: str = "") -> list[str]:
    """The names of the tensors, arrays and floats in ``data`` (nested dicts and lists) holding NaN or inf."""
    import torch

    if isinstance(data, dict):
        return [n for k, v in data.items() for n in _non_finite(v, f"{prefix}[{k!r}]")]
    if isinstance(data, (list, tuple)):
        return [n for k, v in enumerate(data) for n in _non_finite(v, f"{prefix}[{k}]")]
    if isinstance(data, torch.Tensor) and data.is_floating_point():
        return [] if bool(torch.isfinite(data).all()) else [prefix]
    if isinstance(data, float):
        return [] if np.isfinite(data) else [prefix]
    return []


def check_policy_file(data: Any, variables: list[str], where: str) -> None:
    """A checkpoint's ``policy.pt`` (``data``) as ``save_checkpoint`` writes it: ``parameters``
    (a mapping of state dicts), ``variables`` (exactly the model's ``variables``, tensors), all finite."""
    import torch

    if not isinstance(data, dict) or not isinstance(data.get("parameters"), dict):
        raise ValueError(f"{where}: no 'parameters' (a mapping of the model's state dicts)")
    got = data.get("variables")
    if not isinstance(got, dict) or sorted(got) != sorted(variables):
        shown = sorted(map(str, got)) if isinstance(got, dict) else got
        raise ValueError(f"{where}: variables must be {sorted(variables)} (the model's), got {short(shown)}")
    if not all(isinstance(v, torch.Tensor) for v in got.values()):
        raise ValueError(f"{where}: variables must be tensors")
    bad = _non_finite(data["parameters"], "parameters") + _non_finite(got, "variables")
    if bad:
        more = f" and {len(bad) - 3} more" if len(bad) > 3 else ""
        raise ValueError(f"{where}: non-finite values (NaN or inf) in {', '.join(bad[:3])}{more}")


#: The most bytes the step count of ``replay_buffer.npz`` (one integer) may inflate to.
_STEPS_BYTES = 2**16


@contextmanager
def _npz(path: Path, limit: int, members: tuple[str, ...] = ()) -> Iterator[Any]:
    """``np.load(allow_pickle=False)`` of the regular file ``path`` whose members (those named, or
    all) inflate to at most ``limit`` bytes (``ubvms_gym.io.check_archive``); else ValueError naming it."""
    with open_regular(path) as f:
        check_archive(f, str(path), limit, members)
        with np.load(f, allow_pickle=False) as z:
            yield z


def _npz_steps(path: Path) -> int:
    with _npz(path, _STEPS_BYTES, ("num_timesteps.npy",)) as z:
        return int(z["num_timesteps"])


def read_checkpoint(run_dir: Path, needs: tuple[str, ...] = ()) -> tuple[Path, Progress] | None:
    """The published checkpoint of ``run_dir`` and its progress, checked whole; None if there is none.

    ``needs``: the parts this run must have (``vecnormalize.json``, ``replay_buffer.npz``). A part
    missing or at another step raises ValueError naming the folder and what differs.
    """
    from agents.weights import load_torch

    link = run_dir / LINK
    if not link.is_symlink() and not link.exists():
        return None
    if not link.is_symlink():
        raise ValueError(
            f"{run_dir}: {LINK}/ is a checkpoint of an earlier train.py (pickle files: vecnormalize.pkl, "
            "replay_buffer.pkl, last.zip); --resume reads only checkpoints that run no code when loaded"
        )
    folder = _published(run_dir, link)
    where = f"{run_dir}: checkpoint {folder.name}"
    try:
        raw = read_json(folder / "progress.json", "a checkpoint's progress.json")
    except ValueError as exc:
        raise ValueError(f"{where}: no readable progress.json ({exc})") from None
    progress = validated(Progress, raw, f"{where}/progress.json")
    missing = [p for p in ("policy.pt", *needs) if p not in progress.parts or not (folder / p).exists()]
    if missing:
        raise ValueError(f"{where}: incomplete, missing {missing}")
    steps = {"progress.json": progress.num_timesteps, **progress.parts}
    readers: dict[str, Any] = {
        "policy.pt": lambda p: load_torch(p, "a checkpoint's policy.pt")["num_timesteps"],
        "vecnormalize.json": lambda p: read_json(p, "a checkpoint's vecnormalize.json")["num_timesteps"],
        "replay_buffer.npz": _npz_steps,
    }
    for part in progress.parts:
        try:
            steps[f"{part} (its own record)"] = int(readers[part](folder / part))
        except Exception as exc:  # torch, numpy and json each raise their own kinds: all mean unreadable
            raise ValueError(f"{where}/{part}: not readable without pickle: {exc}") from None
    if len(set(steps.values())) != 1:
        raise ValueError(f"{where}: a mixed set, its parts are at different steps: {steps}")
    return folder, progress


def restore(folder: Path, model: Any, venv: Any, progress: Progress) -> None:
    """Load a checkpoint read by ``read_checkpoint`` into a fresh ``model`` and its ``venv``."""
    import torch

    from agents.weights import load_torch

    where = f"{folder}/policy.pt"
    data = load_torch(folder / "policy.pt", "a checkpoint's policy.pt")
    check_policy_file(data, model._get_torch_save_params()[1], where)
    try:
        model.set_parameters(data["parameters"], exact_match=True, device="cpu")
        with torch.no_grad():
            for name, value in data["variables"].items():
                getattr(model, name).copy_(value)
    except (ValueError, RuntimeError, KeyError, TypeError) as exc:  # SB3's and torch's kinds of "does not fit"
        raise ValueError(f"{where}: does not fit the run's model: {cut(str(exc), 500)}") from None
    model.num_timesteps = progress.num_timesteps
    model._n_updates = progress.updates
    if "vecnormalize.json" in progress.parts:
        _restore_norm(read_json(folder / "vecnormalize.json", "a checkpoint's vecnormalize.json"), venv, folder)
    if "replay_buffer.npz" in progress.parts:
        _restore_buffer(folder / "replay_buffer.npz", model.replay_buffer)


_Var = Annotated[Number, Field(ge=0.0)]
_Count = Annotated[Number, Field(gt=0.0)]


class _ObsRms(Model):
    """The observations' running mean and variance (SB3's ``RunningMeanStd``, one per entry)."""

    mean: list[Number]
    var: list[_Var]
    count: _Count


class _RetRms(Model):
    """The return's running mean and variance (shape ())."""

    mean: Number
    var: _Var
    count: _Count


class NormState(Model):
    """``vecnormalize.json`` of a checkpoint: finite statistics, variances >= 0."""

    num_timesteps: _Steps
    obs_rms: _ObsRms
    ret_rms: _RetRms
    returns: list[Number]


def _restore_norm(state: dict[str, Any], venv: Any, folder: Path) -> None:
    """The normaliser of ``venv`` from ``state`` (``NormState``: finite, of the env's shapes)."""
    validated(NormState, state, f"{folder}/vecnormalize.json", what="a checkpoint's vecnormalize.json")
    for key in ("obs_rms", "ret_rms"):
        rms = getattr(venv, key)
        mean, var = np.asarray(state[key]["mean"], dtype=np.float64), np.asarray(state[key]["var"], dtype=np.float64)
        if mean.shape != np.shape(rms.mean) or var.shape != np.shape(rms.var):
            raise ValueError(f"{folder}/vecnormalize.json: {key} has shape {mean.shape}, the env {np.shape(rms.mean)}")
        rms.mean, rms.var, rms.count = mean, var, float(state[key]["count"])
    returns = np.asarray(state["returns"], dtype=np.float64)
    if returns.shape != venv.returns.shape:
        raise ValueError(f"{folder}/vecnormalize.json: returns has shape {returns.shape}, the env {venv.returns.shape}")
    venv.returns = returns


def _restore_buffer(path: Path, buf: Any) -> None:
    """The replay buffer ``buf`` from ``path``: arrays of its shapes, finite, ``pos`` within its rows;
    the file's members inflating to at most the buffer's own arrays and ``_STEPS_BYTES`` each for the rest."""
    own = sum(getattr(buf, k).nbytes for k in _BUFFER_ARRAYS if getattr(buf, k, None) is not None)
    with _npz(path, own + 3 * _STEPS_BYTES) as z:
        for key in _BUFFER_ARRAYS:
            if getattr(buf, key, None) is None:
                continue
            if key not in z or z[key].shape != getattr(buf, key).shape:
                got = z[key].shape if key in z else "nothing"
                raise ValueError(f"{path}: {key} has shape {got}, the run's buffer {getattr(buf, key).shape}")
            values = z[key].astype(getattr(buf, key).dtype)
            if not np.isfinite(values).all():
                raise ValueError(f"{path}: {key} holds {np.size(values) - np.isfinite(values).sum()} non-finite values")
            setattr(buf, key, values)
        pos, full = (z[k] if k in z else None for k in ("pos", "full"))
        if pos is None or pos.shape != () or pos.dtype.kind not in "iu" or not 0 <= int(pos) < buf.buffer_size:
            raise ValueError(
                f"{path}: pos must be an integer in [0, {buf.buffer_size}) (the buffer's rows, its size over the sub-envs), got {short(pos)}"
            )
        if full is None or full.shape != () or full.dtype != np.bool_:
            raise ValueError(f"{path}: full must be true or false, got {short(full)}")
        buf.pos, buf.full = int(pos), bool(full)
