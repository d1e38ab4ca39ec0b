"""Preallocated tensor replay memory of rotated joint states (V-learning transitions)."""
from __future__ import annotations

import numpy as np
import torch

from .features import HUMAN_DIM, SELF_DIM


class ReplayMemory:
    """Ring buffer of (s, r, s', terminal) with s = (self features, human features, mask)."""

    def __init__(self, capacity: int, n_max: int, human_dim: int = HUMAN_DIM, self_dim: int = SELF_DIM):
        self.capacity, self.n_max = capacity, n_max
        self.s_self = torch.zeros(capacity, self_dim)
        self.s_human = torch.zeros(capacity, n_max, human_dim)
        self.s_mask = torch.zeros(capacity, n_max, dtype=torch.bool)
        self.n_self = torch.zeros_like(self.s_self)
        self.n_human = torch.zeros_like(self.s_human)
        self.n_mask = torch.zeros_like(self.s_mask)
        self.reward = torch.zeros(capacity)
        self.terminal = torch.zeros(capacity, dtype=torch.bool)
        self.pos = 0
        self.size = 0

    def __len__(self) -> int:
        return self.size

    def push(self, s, reward: np.ndarray, s_next, terminal: np.ndarray) -> None:
        """Append a batch; s and s_next are (self (K,6), human (K,N,7), mask (K,N)) numpy arrays."""
        k = len(reward)
        if k > self.capacity:  # only the newest rows fit, as if pushed one batch at a time
            s, s_next = tuple(a[-self.capacity:] for a in s), tuple(a[-self.capacity:] for a in s_next)
            reward, terminal, k = reward[-self.capacity:], terminal[-self.capacity:], self.capacity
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
        self.pos = int((self.pos + k) % self.capacity)
        self.size = min(self.size + k, self.capacity)

    def sample(self, batch: int, gen: torch.Generator):
        i = torch.randint(0, self.size, (batch,), generator=gen)
        return ((self.s_self[i], self.s_human[i], self.s_mask[i]), self.reward[i],
                (self.n_self[i], self.n_human[i], self.n_mask[i]), self.terminal[i])
