"""KinematicsNet: four chained unidirectional LSTM stages LP → FP → FA → KV (DESIGN §1)."""

from __future__ import annotations

import torch
from torch import nn

from services.kinematics.features import FA_DIM, FP_DIM, KV_DIM, LP_DIM, NUM_INPUTS

STAGES = ("lp", "fp", "fa", "kv")
STAGE_DIMS = {"lp": LP_DIM, "fp": FP_DIM, "fa": FA_DIM, "kv": KV_DIM}
# The stage whose output each stage receives besides the sensors.
PREVIOUS = {"lp": None, "fp": "lp", "fa": "fp", "kv": "fa"}

State = tuple[torch.Tensor, torch.Tensor]


class Stage(nn.Module):
    """One LSTM stage; its initial state comes from an MLP on the first frame's input."""

    def __init__(self, n_in: int, n_out: int, hidden: int, layers: int, dropout: float) -> None:
        super().__init__()
        self.hidden, self.layers = hidden, layers
        self.init = nn.Sequential(nn.Linear(n_in, hidden), nn.Tanh(),
                                  nn.Linear(hidden, 2 * layers * hidden))
        self.lstm = nn.LSTM(n_in, hidden, layers, batch_first=True,
                            dropout=dropout if layers > 1 else 0.0)
        self.head = nn.Linear(hidden, n_out)

    def initial_state(self, x0: torch.Tensor) -> State:
        z = self.init(x0).view(x0.shape[0], 2, self.layers, self.hidden)
        h0 = torch.tanh(z[:, 0]).transpose(0, 1).contiguous()
        c0 = z[:, 1].transpose(0, 1).contiguous()
        return h0, c0

    def forward(self, x: torch.Tensor, state: State | None = None
                ) -> tuple[torch.Tensor, State]:
        if state is None:
            state = self.initial_state(x[:, 0])
        y, state = self.lstm(x, state)
        return self.head(y), state


class KinematicsNet(nn.Module):
    """Sensors (B, T, NUM_INPUTS) → stage outputs, each (B, T, dim)."""

    def __init__(self, hidden: int = 160, layers: int = 2, dropout: float = 0.2) -> None:
        super().__init__()
        self.config = {"hidden": hidden, "layers": layers, "dropout": dropout}
        self.register_buffer("in_mean", torch.zeros(NUM_INPUTS))
        self.register_buffer("in_std", torch.ones(NUM_INPUTS))
        self.stages = nn.ModuleDict({
            name: Stage(NUM_INPUTS + (STAGE_DIMS[PREVIOUS[name]] if PREVIOUS[name] else 0),
                        STAGE_DIMS[name], hidden, layers, dropout)
            for name in STAGES
        })

    def normalize(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.in_mean) / self.in_std

    def forward(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        """Chained inference: each stage is fed the sensors and the previous stage's output."""
        return self.forward_from(x)[0]

    def forward_from(self, x: torch.Tensor, states: dict[str, State] | None = None
                     ) -> tuple[dict[str, torch.Tensor], dict[str, State]]:
        """`forward` continuing each stage's LSTM from `states` (None: the initial states),
        and the states it ends in: a sequence run a chunk at a time."""
        xn = self.normalize(x)
        out: dict[str, torch.Tensor] = {}
        end: dict[str, State] = {}
        for name in STAGES:
            prev = PREVIOUS[name]
            inp = xn if prev is None else torch.cat([xn, out[prev]], dim=-1)
            out[name], end[name] = self.stages[name](inp, None if states is None
                                                     else states[name])
        return out, end

    def forward_teacher(self, x: torch.Tensor, truth: dict[str, torch.Tensor],
                        noise_std: float = 0.0) -> dict[str, torch.Tensor]:
        """Stage pre-training: each stage is fed the true previous-stage output (+ noise)."""
        xn = self.normalize(x)
        out: dict[str, torch.Tensor] = {}
        for name in STAGES:
            prev = PREVIOUS[name]
            if prev is None:
                inp = xn
            else:
                p = truth[prev]
                if noise_std > 0:
                    p = p + noise_std * torch.randn_like(p)
                inp = torch.cat([xn, p], dim=-1)
            out[name], _ = self.stages[name](inp)
        return out


def split_targets(y: torch.Tensor) -> dict[str, torch.Tensor]:
    """Stacked targets (…, LP+FP+FA+KV) → per-stage tensors."""
    parts = torch.split(y, [STAGE_DIMS[s] for s in STAGES], dim=-1)
    return dict(zip(STAGES, parts, strict=True))


def stack_outputs(out: dict[str, torch.Tensor]) -> torch.Tensor:
    return torch.cat([out[s] for s in STAGES], dim=-1)
