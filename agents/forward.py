"""The deterministic action of a shipped policy in NumPy, one row at a time: batch-size invariant.

torch's batched matrix products round differently with the batch size, so a network's action for
one observation moved by float32 rounding when other rows were beside it (SAC's returns by up to
2e-3 between 3 and 10 seeds), and the leaderboard had to score learned entrants one seed at a time.
Here every row is its own vector-matrix product (``baselines.controllers.row_products``), so
a row's action is the same in any batch, and the leaderboard scores all seeds of a learned entrant
in one batch like a baseline's.

The deterministic action, as SB3's ``predict(..., deterministic=True)`` computes it (float32):

* PPO: ``clip(action_net(policy_net(obs)), -1, 1)`` (the Gaussian's mean, clipped to the box);
* SAC and TQC: ``tanh(mu(latent_pi(obs)))`` (the squashed Gaussian's mode; the box is [-1, 1]);
* RecurrentPPO: PPO's, over the last layer's output ``h`` of the actor's LSTM (``step``), which
  PyTorch's ``nn.LSTM`` computes as ``i, f, g, o = W_ih x + b_ih + W_hh h + b_hh`` (four blocks of
  ``H`` rows), ``c' = s(f) c + s(i) tanh(g)``, ``h' = s(o) tanh(c')`` with ``s`` the logistic function;
  each further layer reads the ``h'`` of the one before.

Hidden layers are ``act(W x + b)`` with the card's activation (SB3's defaults: tanh for PPO, ReLU
for SAC). The features extractor of a flat Box observation is the identity. ``tanh``, the logistic
function and ELU's ``expm1`` are ``agents.activations``': the same bits on any CPU, unlike NumPy's
float32 loops (docs/leaderboard.md, "Rounding").
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from agents import activations
from agents.algos import ALGOS
from baselines.controllers import row_products

#: Hidden-layer prefix and action head of each algorithm's ``state_dict``.
PARTS = {name: a.actor for name, a in ALGOS.items()}
#: SB3's default activation per algorithm (``activation_fn`` absent from the card).
DEFAULT_ACTIVATION = {name: a.default_activation for name, a in ALGOS.items()}


def _leaky_relu(x: np.ndarray) -> np.ndarray:
    return np.where(x >= 0, x, np.float32(0.01) * x)  # torch's default slope


def _elu(x: np.ndarray) -> np.ndarray:
    return np.where(x > 0, x, activations.expm1(np.minimum(x, np.float32(0))))


ACTIVATIONS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "tanh": activations.tanh,
    "relu": lambda x: np.maximum(x, np.float32(0)),
    "elu": _elu,
    "leaky_relu": _leaky_relu,
}


def _rows(x: np.ndarray, weight: np.ndarray, bias: np.ndarray) -> np.ndarray:
    """``x W^T + b`` row by row, (n, k) -> (n, m): each row's product is independent of the others."""
    return row_products(x, weight) + bias


def _to_np(v: Any) -> np.ndarray:
    return np.asarray(v.detach().cpu().numpy() if hasattr(v, "detach") else v, dtype=np.float32)


#: An LSTM's state as SB3's recurrent ``predict`` carries it: ``(h, c)``, each (layers, n, H) float32.
LstmState = tuple[np.ndarray, np.ndarray]


class NumpyActor:
    """``__call__(obs) -> action``: the deterministic action (n, act_dim) float32 of (n, obs_dim) float32;
    a recurrent one's ``step(obs, state) -> (action, state)``.

    Built from a policy ``state_dict`` (tensors or arrays) and the card's algorithm and activation.
    """

    def __init__(self, state: dict[str, Any], algo: str, activation: str | None = None) -> None:
        prefix, head = PARTS[algo]
        hidden = sorted(int(k.split(".")[-2]) for k in state if k.startswith(prefix + ".") and k.endswith(".weight"))
        self.layers = [(_to_np(state[f"{prefix}.{i}.weight"]), _to_np(state[f"{prefix}.{i}.bias"])) for i in hidden]
        self.head = (_to_np(state[f"{head}.weight"]), _to_np(state[f"{head}.bias"]))
        self.act = ACTIVATIONS[activation or DEFAULT_ACTIVATION[algo]]
        self.squash = ALGOS[algo].squash
        self.obs_dim = (self.layers[0] if self.layers else self.head)[0].shape[1]
        lstm = ALGOS[algo].lstm
        #: Per LSTM layer: (W_ih, W_hh, b_ih + b_hh); empty for a feed-forward policy.
        self.lstm = [
            (_to_np(state[f"{lstm}.weight_ih_l{k}"]), _to_np(state[f"{lstm}.weight_hh_l{k}"]),
             _to_np(state[f"{lstm}.bias_ih_l{k}"]) + _to_np(state[f"{lstm}.bias_hh_l{k}"]))
            for k in range(sum(1 for key in state if lstm and key.startswith(f"{lstm}.weight_ih_l")))
        ]  # fmt: skip
        if self.lstm:
            self.obs_dim = self.lstm[0][0].shape[1]

    @property
    def recurrent(self) -> bool:
        """Whether the actor reads the observation through an LSTM (``step``, not ``__call__``)."""
        return bool(self.lstm)

    def zero_state(self, n: int) -> LstmState:
        """The LSTM's state at an episode's start for ``n`` rows: zeros, as SB3's."""
        shape = (len(self.lstm), n, self.lstm[0][1].shape[1])
        return np.zeros(shape, dtype=np.float32), np.zeros(shape, dtype=np.float32)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        if self.recurrent:
            raise TypeError("a recurrent actor's action needs its state: call step(obs, state)")
        return self._head(np.asarray(obs, dtype=np.float32).reshape(-1, self.obs_dim))

    def step(self, obs: np.ndarray, state: LstmState) -> tuple[np.ndarray, LstmState]:
        """The action (n, act_dim) for ``obs`` (n, obs_dim) and the LSTM's state after it (module docstring)."""
        x = np.asarray(obs, dtype=np.float32).reshape(-1, self.obs_dim)
        hs, cs = [], []
        for (w_ih, w_hh, bias), h, c in zip(self.lstm, *state, strict=True):
            i, f, g, o = np.split(_rows(x, w_ih, bias) + row_products(h, w_hh), 4, axis=1)
            c = activations.logistic(f) * c + activations.logistic(i) * activations.tanh(g)
            x = activations.logistic(o) * activations.tanh(c)
            hs.append(x)
            cs.append(c)
        return self._head(x), (np.stack(hs), np.stack(cs))

    def _head(self, x: np.ndarray) -> np.ndarray:
        for weight, bias in self.layers:
            x = self.act(_rows(x, weight, bias))
        out = _rows(x, *self.head)
        return activations.tanh(out) if self.squash else np.clip(out, np.float32(-1), np.float32(1))
