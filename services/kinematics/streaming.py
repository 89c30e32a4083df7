"""Stateful frame-by-frame KinematicsNet for live use, in numpy (low per-call overhead).

It runs the same weights as the torch model; `KinematicsStream.step` on every frame equals
whole-sequence inference to float32 precision.
"""

from __future__ import annotations

import numpy as np

from services.kinematics.model import PREVIOUS, STAGES, KinematicsNet


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 * np.tanh(0.5 * x) + 0.5


class _StageWeights:
    def __init__(self, stage) -> None:
        sd = {k: v.detach().cpu().numpy().astype(np.float32) for k, v in
              stage.state_dict().items()}
        self.hidden, self.layers = stage.hidden, stage.layers
        self.w_ih = [sd[f"lstm.weight_ih_l{i}"].T.copy() for i in range(self.layers)]
        self.w_hh = [sd[f"lstm.weight_hh_l{i}"].T.copy() for i in range(self.layers)]
        self.b = [sd[f"lstm.bias_ih_l{i}"] + sd[f"lstm.bias_hh_l{i}"] for i in range(self.layers)]
        self.init = [(sd["init.0.weight"].T.copy(), sd["init.0.bias"]),
                     (sd["init.2.weight"].T.copy(), sd["init.2.bias"])]
        self.head = (sd["head.weight"].T.copy(), sd["head.bias"])

    def initial_state(self, x0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        z = np.tanh(x0 @ self.init[0][0] + self.init[0][1]) @ self.init[1][0] + self.init[1][1]
        z = z.reshape(2, self.layers, self.hidden)
        return np.tanh(z[0]), z[1].copy()

    def step(self, x: np.ndarray, h: np.ndarray, c: np.ndarray) -> np.ndarray:
        H = self.hidden
        inp = x
        for i in range(self.layers):
            g = inp @ self.w_ih[i] + h[i] @ self.w_hh[i] + self.b[i]
            c[i] = _sigmoid(g[H:2 * H]) * c[i] + _sigmoid(g[:H]) * np.tanh(g[2 * H:3 * H])
            h[i] = _sigmoid(g[3 * H:]) * np.tanh(c[i])
            inp = h[i]
        return inp @ self.head[0] + self.head[1]


class KinematicsStream:
    """Feed one frame of sensor features at a time; get that frame's stacked outputs."""

    def __init__(self, model: KinematicsNet) -> None:
        self.mean = model.in_mean.numpy().astype(np.float32)
        self.std = model.in_std.numpy().astype(np.float32)
        self.stages = {name: _StageWeights(model.stages[name]) for name in STAGES}
        self.reset()

    def reset(self) -> None:
        """Start a new sequence (the next frame initialises the LSTM states)."""
        self.state: dict[str, tuple[np.ndarray, np.ndarray]] | None = None

    def step(self, x: np.ndarray) -> np.ndarray:
        """x (NUM_INPUTS,) float32 → outputs (LP+FP+FA+KV,) float32."""
        xn = (x.astype(np.float32) - self.mean) / self.std
        first = self.state is None
        if first:
            self.state = {}
        outs: dict[str, np.ndarray] = {}
        for name in STAGES:
            prev = PREVIOUS[name]
            inp = xn if prev is None else np.concatenate([xn, outs[prev]])
            st = self.stages[name]
            if first:
                self.state[name] = st.initial_state(inp)
            h, c = self.state[name]
            outs[name] = st.step(inp, h, c)
        return np.concatenate([outs[s] for s in STAGES])
