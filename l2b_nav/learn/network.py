"""SARL value network (Chen et al. 2019) with masks for any number of humans."""
from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

from .features import HUMAN_DIM, SELF_DIM


def mlp(sizes: list[int], last_relu: bool = False) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2 or last_relu:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


class ValueNetwork(nn.Module):
    """V(s^jn): per-human MLP, attention over [e_i, mean(e)], weighted sum, value MLP (CrowdNav sizes).

    ``mask`` (B, N) marks real humans; padded rows get zero attention and do not enter the
    mean, so padding never changes the value. With no human the crowd feature is zero.
    """

    def __init__(self, mlp1=(150, 100), mlp2=(100, 50), attention=(100, 100), mlp3=(150, 100, 100),
                 human_dim: int = HUMAN_DIM, self_dim: int = SELF_DIM):
        super().__init__()
        self.sizes = {"mlp1": list(mlp1), "mlp2": list(mlp2), "attention": list(attention), "mlp3": list(mlp3)}
        if human_dim != HUMAN_DIM:  # response features (learn.features); older files have no such key
            self.sizes["human_dim"] = int(human_dim)
        if self_dim != SELF_DIM:  # heading features (unicycle models, learn.features); holonomic files have none
            self.sizes["self_dim"] = int(self_dim)
        self.human_dim, self.self_dim = int(human_dim), int(self_dim)
        d_in = self_dim + human_dim
        self.mlp1 = mlp([d_in, *mlp1], last_relu=True)
        self.mlp2 = mlp([mlp1[-1], *mlp2])
        self.attention = mlp([2 * mlp1[-1], *attention, 1])
        self.mlp3 = mlp([self_dim + mlp2[-1], *mlp3, 1])
        # the Linear layers of each MLP, for the functional forward pass (the same module objects)
        self._linears = tuple(tuple(m for m in seq if isinstance(m, nn.Linear))
                              for seq in (self.mlp1, self.mlp2, self.attention, self.mlp3))

    def forward(self, self_f: torch.Tensor, human_f: torch.Tensor, mask: torch.Tensor | None,
                segments: list[int] | None = None) -> torch.Tensor:
        """``mask`` None: every row of ``human_f`` is a real human (N >= 1), as in one robot's lookahead;
        the same values bit for bit as an all-true mask (tested), without the masking operations.
        ``segments``: the states are consecutive groups of these sizes, each one decision's pass (batched exact
        evaluation): the value of every state is then bit for bit the one of its group's own pass (:func:`_dense`)."""
        # The layers are applied with functional calls instead of through nn.Sequential: the same
        # operations in the same order (bit for bit, tested), without the per-module call overhead.
        beside = _beside_humans  # a per-state row next to each of its N humans: (B, d) -> (B, 1, d)
        e, h = self._embed(human_f, self_f, beside)  # (B, N, 100), (B, N, 50)
        if mask is None:  # x * 1 and a count of N: what the masked lines below compute for an all-true mask
            mean = e.sum(1) / e.new_full((e.shape[0], 1), float(e.shape[1]))
            weights = torch.softmax(self._scores(e, mean, beside, segments), dim=1)
            return self._value(self_f, (weights[..., None] * h).sum(1), segments)
        m = mask.to(e.dtype)[..., None]
        count = m.sum(1).clamp(min=1.0)
        mean = (e * m).sum(1) / count  # (B, 100)
        scores = self._scores(e, mean, beside, segments)
        scores = scores.masked_fill(~mask, float("-inf"))
        weights = torch.softmax(scores, dim=1)
        weights = torch.nan_to_num(weights, nan=0.0)  # rows with no human at all
        crowd = (weights[..., None] * h).sum(1)  # (B, 50)
        return self._value(self_f, crowd, segments)

    def forward_packed(self, self_f: torch.Tensor, human_f: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """The same V(s^jn) with the per-human layers run on the real humans only (``mask``), not on
        the padding rows :meth:`forward` computes and then ignores: fewer rows when a batch mixes
        crowd sizes (training, ``TrainConfig.pack_humans``). Equal to :meth:`forward` up to float
        rounding (the sums over humans run in another order; tested), not bit for bit."""
        rows, cols = mask.nonzero(as_tuple=True)  # (state, human) of every real human, state-major

        def beside(x: torch.Tensor) -> torch.Tensor:  # a per-state row next to each real human: (B, d) -> (H, d)
            return x[rows]

        e, h = self._embed(human_f[rows, cols], self_f, beside)  # (H, 100), (H, 50)
        b = self_f.shape[0]
        count = mask.sum(1).clamp(min=1).to(e.dtype)[:, None]
        mean = e.new_zeros(b, e.shape[-1]).index_add(0, rows, e) / count  # (B, 100)
        scores = self._scores(e, mean, beside)  # (H,)
        padded = scores.new_full(mask.shape, float("-inf")).index_put((rows, cols), scores)
        weights = torch.nan_to_num(torch.softmax(padded, dim=1), nan=0.0)[rows, cols].to(h.dtype)  # no human: 0
        crowd = h.new_zeros(b, h.shape[-1]).index_add(0, rows, weights[:, None] * h)  # (B, 50)
        return self._value(self_f, crowd)

    def _embed(self, humans: torch.Tensor, self_f: torch.Tensor, beside) -> tuple[torch.Tensor, torch.Tensor]:
        """(e_i, h_i) = (mlp1([s, h_i]), mlp2(e_i)); mlp1's first layer is split so that its robot part is
        computed once per state and put ``beside`` each human."""
        mlp1, mlp2 = self._linears[:2]
        first, d_self = mlp1[0], self_f.shape[-1]
        e = torch.relu(F.linear(humans, first.weight[:, d_self:])
                       + beside(F.linear(self_f, first.weight[:, :d_self], first.bias)))
        e = _dense(mlp1[1:], e, last_relu=True)
        return e, _dense(mlp2, e)

    def _scores(self, e: torch.Tensor, mean: torch.Tensor, beside, segments=None) -> torch.Tensor:
        """Attention score of each human, attention([e_i, mean(e)]), with the mean part of the first layer
        computed once per state."""
        first, d_e = self._linears[2][0], e.shape[-1]
        a = F.linear(e, first.weight[:, :d_e]) + beside(F.linear(mean, first.weight[:, d_e:], first.bias))
        return _dense(self._linears[2][1:], torch.relu(a), segments=segments).squeeze(-1)

    def _value(self, self_f: torch.Tensor, crowd: torch.Tensor, segments=None) -> torch.Tensor:
        """mlp3([s, crowd feature])."""
        return _dense(self._linears[3], torch.cat([self_f, crowd], dim=-1), segments=segments).squeeze(-1)


def _beside_humans(x: torch.Tensor) -> torch.Tensor:
    """A per-state row (B, d) broadcast next to each human of the state, (B, 1, d)."""
    return x[:, None, :]


def _dense(layers, x: torch.Tensor, last_relu: bool = False, segments: list[int] | None = None) -> torch.Tensor:
    """``x`` through Linear ``layers`` with a ReLU between two of them (and after the last with
    ``last_relu``): what the nn.Sequential of :func:`mlp` computes. With ``segments`` (group sizes along the
    first axis) a layer with one output runs on each group alone (:func:`_per_segment`)."""
    for i, layer in enumerate(layers):
        if segments is not None and layer.out_features == 1:
            x = _per_segment(layer, x, segments)
        else:
            x = F.linear(x, layer.weight, layer.bias)
        if last_relu or i < len(layers) - 1:
            x = torch.relu(x)
    return x


def _per_segment(layer: nn.Linear, x: torch.Tensor, segments: list[int]) -> torch.Tensor:
    """A one-output Linear layer on each group of ``segments`` rows of ``x`` alone, concatenated.

    MKL's matrix-vector product rounds the last (rows mod 4) rows of a call differently from the others, so a
    value depends on where its row falls in the call; layers with many outputs give every row the same bits for
    any call of 4 or more rows (tested for the sizes of this network). Group inputs start 16-byte aligned
    (copied if not): results also depend on an input misaligned by less (tested)."""
    parts = [p if p.data_ptr() % 16 == 0 else p.clone() for p in x.split(segments)]
    return torch.cat([F.linear(p, layer.weight, layer.bias) for p in parts])


def joint_forward(net: ValueNetwork, self_f: torch.Tensor, human_f: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """The same V(s^jn) with mlp1 applied to the concatenated joint state [s, h_i] of every human
    (CrowdNav's form): the reference that tests compare :meth:`ValueNetwork.forward` with and that
    ``bench train`` times it against."""
    b, n, _ = human_f.shape
    e = net.mlp1(torch.cat([self_f[:, None, :].expand(b, n, self_f.shape[-1]), human_f], dim=-1))
    h = net.mlp2(e)
    m = mask.to(e.dtype)[..., None]
    mean = (e * m).sum(1) / m.sum(1).clamp(min=1.0)
    scores = net.attention(torch.cat([e, mean[:, None, :].expand_as(e)], dim=-1)).squeeze(-1)
    weights = torch.nan_to_num(torch.softmax(scores.masked_fill(~mask, float("-inf")), dim=1), nan=0.0)
    return net.mlp3(torch.cat([self_f, (weights[..., None] * h).sum(1)], dim=-1)).squeeze(-1)
