"""Preallocated tensor replay memory of rotated joint states (V-learning transitions)."""
from __future__ import annotations

import numpy as np
import torch

from .features import HUMAN_DIM, SELF_DIM


def no_ceiling(k: int) -> np.ndarray:
    """Ceilings of k transitions whose TD target is not clipped."""
    return np.full(k, np.inf)


class ReplayMemory:
    """Ring buffer of (s, r, s', terminal, ceiling) with s = (self features, human features, mask);
    ceiling is an upper bound on V(s') for the TD target (+inf = none, ``TrainConfig.td_value_bound``)."""

    def __init__(self, capacity: int, n_max: int, human_dim: int = HUMAN_DIM):
        self.capacity, self.n_max = capacity, n_max
        self.s_self = torch.zeros(capacity, SELF_DIM)
        self.s_human = torch.zeros(capacity, n_max, human_dim)
        self.s_mask = torch.zeros(capacity, n_max, dtype=torch.bool)
        self.n_self = torch.zeros_like(self.s_self)
        self.n_human = torch.zeros_like(self.s_human)
        self.n_mask = torch.zeros_like(self.s_mask)
        self.reward = torch.zeros(capacity)
        self.terminal = torch.zeros(capacity, dtype=torch.bool)
        self.ceiling = torch.full((capacity,), float("inf"))
        self.pos = 0
        self.size = 0

    def __len__(self) -> int:
        return self.size

    def push(self, s, reward: np.ndarray, s_next, terminal: np.ndarray, ceiling: np.ndarray | None = None) -> None:
        """Append a batch; s and s_next are (self (K,6), human (K,N,7), mask (K,N)) numpy arrays,
        ceiling (K,) bounds V(s') in the TD target (None: +inf, no clip)."""
        k = len(reward)
        ceiling = no_ceiling(k) if ceiling is None else ceiling
        if k > self.capacity:  # only the newest rows fit, as if pushed one batch at a time
            s, s_next = tuple(a[-self.capacity:] for a in s), tuple(a[-self.capacity:] for a in s_next)
            reward, terminal, k = reward[-self.capacity:], terminal[-self.capacity:], self.capacity
            ceiling = ceiling[-self.capacity:]
        idx = (self.pos + np.arange(k)) % self.capacity
        n = s[1].shape[1]
        for dst, src in ((self.s_self, s[0]), (self.n_self, s_next[0])):
            dst[idx] = torch.as_tensor(src, dtype=torch.float32)
        for dst, src in ((self.s_human, s[1]), (self.n_human, s_next[1])):
            dst[idx] = 0.0
            dst[idx, :n] = torch.as_tensor(src, dtype=torch.float32)
        for dst, src in ((self.s_mask, s[2]), (self.n_mask, s_next[2])):
            dst[idx] = False
            dst[idx, :n] = torch.as_tensor(src)
        self.reward[idx] = torch.as_tensor(reward, dtype=torch.float32)
        self.terminal[idx] = torch.as_tensor(terminal)
        self.ceiling[idx] = torch.as_tensor(ceiling, dtype=torch.float32)
        self.pos = int((self.pos + k) % self.capacity)
        self.size = min(self.size + k, self.capacity)

    def sample(self, batch: int, gen: torch.Generator):
        i = torch.randint(0, self.size, (batch,), generator=gen)
        return ((self.s_self[i], self.s_human[i], self.s_mask[i]), self.reward[i],
                (self.n_self[i], self.n_human[i], self.n_mask[i]), self.terminal[i], self.ceiling[i])


class EpisodeStaging:
    """Holds each world's transitions until its episode ends, so whole episodes can be kept or
    dropped by outcome (CrowdNav stores only success and collision episodes in its memory)."""

    def __init__(self, num: int):
        self.rows: list[list[tuple]] = [[] for _ in range(num)]

    def add(self, s, reward: np.ndarray, s_next, terminal: np.ndarray, ceiling: np.ndarray | None = None) -> None:
        """Append one step of every world (arrays as in :meth:`ReplayMemory.push`); rows are copied."""
        ceiling = no_ceiling(len(reward)) if ceiling is None else ceiling
        for k in range(len(reward)):
            self.rows[k].append((s[0][k].copy(), s[1][k].copy(), s[2][k].copy(), reward[k],
                                 s_next[0][k].copy(), s_next[1][k].copy(), s_next[2][k].copy(), terminal[k],
                                 ceiling[k]))

    def pop(self, k: int):
        """World ``k``'s episode as ``(s, reward, s_next, terminal, ceiling)`` batches; empties its buffer."""
        cols = [np.stack(c) for c in zip(*self.rows[k])]
        self.rows[k] = []
        return (cols[0], cols[1], cols[2]), cols[3], (cols[4], cols[5], cols[6]), cols[7], cols[8]
