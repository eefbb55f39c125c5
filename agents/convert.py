"""Convert legacy SB3 zips to the safe format: ``NAME.pt`` weights and the architecture in ``NAME.json``.

    python -m agents.convert agents/pretrained/ppo__s0.zip [...]

A one-off, trusted step: it unpickles each zip (which runs any code the zip holds), so convert only
zips you trust, such as the ones this project trained. The card gains ``policy_kwargs`` (layer
widths, activation) and ``updates``; the converted agent gives the zip's actions exactly.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from agents.algos import ALGOS
from agents.cards import read_card_file
from agents.weights import activation_name, check_finite, check_weights, read_weights, save_weights
from ubvms_gym.cli import exits_on_write_failure
from ubvms_gym.io import atomic_write, cut

_ARCH_KEYS = ("net_arch", "log_std_init", "n_critics", "n_quantiles", "lstm_hidden_size", "n_lstm_layers")


def convert(zip_path: Path) -> Path:
    """Write ``NAME.pt`` beside ``zip_path`` and the architecture into ``NAME.json``; returns the .pt.

    A missing or unreadable zip or card, or weights the card contradicts, raise ValueError naming
    the file (and the card's key) before anything is written.
    """
    if zip_path.suffix != ".zip" or not zip_path.is_file():
        raise ValueError(f"{zip_path}: no such SB3 zip (a NAME.zip file beside its card NAME.json)")
    card_path = zip_path.with_suffix(".json")
    card = read_card_file(card_path)
    try:
        model = ALGOS[card["algo"]].cls().load(str(zip_path), device="cpu")
    except Exception as exc:  # zipfile, pickle, torch and SB3 each raise their own kinds: all mean unreadable
        raise ValueError(
            f"{zip_path}: not a readable SB3 {card['algo']} zip: {type(exc).__name__}: {cut(str(exc), 300)}"
        ) from None
    kw = model.policy_kwargs
    arch = {k: kw[k] for k in _ARCH_KEYS if k in kw}
    if "activation_fn" in kw:
        arch["activation_fn"] = activation_name(kw["activation_fn"])
    card = {**card, "policy_kwargs": arch, "updates": int(model._n_updates)}
    state = {k: v.detach().cpu().clone() for k, v in model.policy.state_dict().items()}
    check_finite(state, str(zip_path))
    check_weights(card, state, str(card_path))  # before anything is written: no .pt beside a contradicting card
    weights = save_weights(model.policy, zip_path.with_suffix(".pt"))  # atomically
    check_weights(card, read_weights(weights), str(card_path))
    read_card_file(atomic_write(card_path, json.dumps(card, indent=1)))
    return weights


@exits_on_write_failure("convert.py")
def main(argv: list[str] | None = None) -> int:
    """Convert each zip named on the command line."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("zips", nargs="+", type=Path, help="SB3 zips with their NAME.json cards (trusted)")
    for path in p.parse_args(argv).zips:
        target = path.with_suffix(".pt")
        if target.exists() and not target.is_file():  # the atomic rename would fail with a traceback
            p.error(f"{target}: is a folder (or another non-file), not a weights file it can replace")
        try:
            print(convert(path))
        except ValueError as exc:
            p.error(str(exc))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
