"""Value network and joint-state features: masks, rotation invariance, zero humans."""
import numpy as np
import pytest
import torch

from l2b_nav.learn.features import closest_only, rotate, to_tensors
from l2b_nav.learn.network import ValueNetwork, joint_forward
from l2b_nav.learn.planner import pad_humans


def _scene(rng, n):
    robot = np.array([rng.uniform(-3, 3), rng.uniform(-3, 3), 0.3, -0.4, 0.3, rng.uniform(-3, 3), 3.5, 1.0, 0.0, 1.0])
    humans = np.concatenate([rng.uniform(-4, 4, (n, 2)), rng.uniform(-1, 1, (n, 2)), np.full((n, 1), 0.3)], axis=1)
    return robot, humans


def _value(net, robot, humans, n_max=None):
    h, m = pad_humans([humans], n_max)
    s, hf = rotate(robot[None], h)
    with torch.no_grad():
        return float(net(*to_tensors(s, hf, m))[0])


@pytest.fixture(scope="module")
def net():
    torch.manual_seed(0)
    return ValueNetwork().eval()


def test_padding_does_not_change_value(net):
    robot, humans = _scene(np.random.default_rng(1), 5)
    v5 = _value(net, robot, humans)
    for n_max in (6, 12, 40):
        assert _value(net, robot, humans, n_max) == pytest.approx(v5, abs=1e-6)


def test_padding_rows_content_is_ignored(net):
    robot, humans = _scene(np.random.default_rng(2), 3)
    h, m = pad_humans([humans], 8)
    s, hf = rotate(robot[None], h)
    hf2 = hf.copy()
    hf2[0, 3:] = 99.0  # garbage in padded rows
    with torch.no_grad():
        a = net(*to_tensors(s, hf, m))
        b = net(*to_tensors(s, hf2, m))
    assert torch.allclose(a, b)


def test_human_order_does_not_matter(net):
    robot, humans = _scene(np.random.default_rng(3), 7)
    perm = np.random.default_rng(4).permutation(7)
    assert _value(net, robot, humans[perm]) == pytest.approx(_value(net, robot, humans), abs=1e-5)


def test_rotation_and_translation_invariance(net):
    robot, humans = _scene(np.random.default_rng(5), 6)
    v = _value(net, robot, humans)
    for angle, shift in ((0.7, (1.0, -2.0)), (np.pi, (0.0, 0.0)), (-2.1, (5.0, 3.0))):
        c, s = np.cos(angle), np.sin(angle)
        rot = np.array([[c, -s], [s, c]])
        r2, h2 = robot.copy(), humans.copy()
        r2[0:2] = rot @ robot[0:2] + shift
        r2[2:4] = rot @ robot[2:4]
        r2[5:7] = rot @ robot[5:7] + shift
        h2[:, 0:2] = humans[:, 0:2] @ rot.T + shift
        h2[:, 2:4] = humans[:, 2:4] @ rot.T
        assert _value(net, r2, h2) == pytest.approx(v, abs=1e-5)


def test_rotated_frame_points_x_to_goal():
    robot = np.array([1.0, 1.0, 0.0, 1.0, 0.3, 1.0, 5.0, 1.0, 0.0, 1.0])  # goal straight up (+y)
    humans = np.array([[1.0, 2.0, 0.0, -1.0, 0.3]])
    s, h = rotate(robot[None], humans[None])
    assert s[0, 0] == pytest.approx(4.0)  # d_g
    assert s[0, 3] == pytest.approx(1.0) and s[0, 4] == pytest.approx(0.0)  # moving towards the goal = +x
    assert h[0, 0, 0] == pytest.approx(1.0) and h[0, 0, 1] == pytest.approx(0.0, abs=1e-9)
    assert h[0, 0, 2] == pytest.approx(-1.0)  # human walks towards the robot
    assert h[0, 0, 5] == pytest.approx(1.0) and h[0, 0, 6] == pytest.approx(0.6)


def test_zero_humans_is_valid(net):
    robot, _ = _scene(np.random.default_rng(6), 0)
    v = _value(net, robot, np.zeros((0, 5)))
    assert np.isfinite(v)
    # and equals the value with only padded rows
    assert _value(net, robot, np.zeros((0, 5)), 5) == pytest.approx(v, abs=1e-6)


def test_closest_only_keeps_one_valid_human():
    robot, humans = _scene(np.random.default_rng(7), 5)
    h, m = pad_humans([humans], 8)
    _, hf = rotate(robot[None], h)
    keep = closest_only(hf, m)
    assert keep.sum() == 1
    surface = np.linalg.norm(humans[:, :2] - robot[:2], axis=1) - 0.6
    assert keep[0, int(np.argmin(surface))]


def test_forward_equals_the_joint_state_reference_with_gradients():
    torch.manual_seed(1)
    net = ValueNetwork(human_dim=9)
    s, h = torch.randn(7, 6), torch.randn(7, 5, 9)
    mask = torch.arange(5)[None] < torch.tensor([5, 3, 1, 0, 5, 2, 4])[:, None]  # one state without humans
    fast, ref = net(s, h, mask), joint_forward(net, s, h, mask)
    torch.testing.assert_close(fast, ref, atol=1e-6, rtol=1e-5)
    g_fast = torch.autograd.grad(fast.sum(), list(net.parameters()))
    g_ref = torch.autograd.grad(ref.sum(), list(net.parameters()))
    for a, b in zip(g_fast, g_ref):
        torch.testing.assert_close(a, b, atol=1e-5, rtol=1e-4)


def _sequential_forward(net, s, h, mask):
    """The forward pass as it was written before the functional calls, through the nn.Sequential
    modules: the bundled models' tables were measured with it, so it must stay equal bit for bit."""
    first, d_self = net.mlp1[0], s.shape[-1]
    e = net.mlp1[1:](torch.nn.functional.linear(h, first.weight[:, d_self:])
                     + torch.nn.functional.linear(s, first.weight[:, :d_self], first.bias)[:, None, :])
    hh = net.mlp2(e)
    m = mask.to(e.dtype)[..., None]
    mean = (e * m).sum(1) / m.sum(1).clamp(min=1.0)
    first = net.attention[0]
    a = (torch.nn.functional.linear(e, first.weight[:, :e.shape[-1]])
         + torch.nn.functional.linear(mean, first.weight[:, e.shape[-1]:], first.bias)[:, None, :])
    scores = net.attention[1:](a).squeeze(-1).masked_fill(~mask, float("-inf"))
    weights = torch.nan_to_num(torch.softmax(scores, dim=1), nan=0.0)
    return net.mlp3(torch.cat([s, (weights[..., None] * hh).sum(1)], dim=-1)).squeeze(-1)


@pytest.mark.parametrize("human_dim", [7, 9])
def test_forward_equals_the_sequential_modules_bit_for_bit(human_dim):
    torch.manual_seed(2)
    net = ValueNetwork(human_dim=human_dim)
    for b, n in ((17, 20), (1, 1), (40, 6), (3, 0)):
        s, h = torch.randn(b, 6), torch.randn(b, n, human_dim)
        mask = torch.rand(b, n) > 0.2
        new, old = net(s, h, mask), _sequential_forward(net, s, h, mask)
        assert torch.equal(new, old)
        for a, c in zip(torch.autograd.grad(new.sum(), list(net.parameters())),
                        torch.autograd.grad(old.sum(), list(net.parameters()))):
            assert torch.equal(a, c)


@pytest.mark.parametrize("bf16", [False, True])
def test_forward_without_a_mask_equals_an_all_true_mask_bit_for_bit(bf16):
    """mask None (one robot's lookahead: every row a real human) skips the masking operations and gives the
    same values and gradients bit for bit, in fp32 and under the bf16 autocast of acting."""
    torch.manual_seed(3)
    net = ValueNetwork(human_dim=9)
    for b, n in ((17, 20), (1, 1), (17, 7), (32, 13), (3, 3)):
        s, h = torch.randn(b, 6) * 3, torch.randn(b, n, 9) * 3
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            bare, masked = net(s, h, None), net(s, h, torch.ones(b, n, dtype=torch.bool))
        assert torch.equal(bare, masked)
        for a, c in zip(torch.autograd.grad(bare.float().sum(), list(net.parameters())),
                        torch.autograd.grad(masked.float().sum(), list(net.parameters()))):
            assert torch.equal(a, c)


def test_a_copied_network_computes_with_its_own_layers():
    """The training's target network is a deepcopy: its forward pass must use the copy's weights."""
    import copy

    torch.manual_seed(3)
    net = ValueNetwork()
    target = copy.deepcopy(net)
    assert target._linears[0][0] is target.mlp1[0] and target._linears[3][-1] is target.mlp3[-1]
    s, h, mask = torch.randn(4, 6), torch.randn(4, 3, 7), torch.ones(4, 3, dtype=torch.bool)
    before = target(s, h, mask)
    with torch.no_grad():
        net.mlp3[-1].bias += 1.0
    assert torch.equal(target(s, h, mask), before) and not torch.equal(net(s, h, mask), before)


@pytest.mark.parametrize("human_dim", [7, 9])
def test_packed_forward_equals_the_padded_forward_with_gradients(human_dim):
    """forward_packed skips the padding rows; values and gradients agree with forward up to rounding,
    for states with every crowd size of a training batch, with no human at all, and with padding rows
    holding garbage (as the replay memory's zeroed rows never do)."""
    torch.manual_seed(4)
    net = ValueNetwork(human_dim=human_dim)
    counts = torch.tensor([20, 5, 0, 10, 15, 1, 20, 0])
    mask = torch.arange(20)[None] < counts[:, None]
    s, h = torch.randn(len(counts), 6), torch.randn(len(counts), 20, human_dim) * 3.0
    padded, packed = net(s, h, mask), net.forward_packed(s, h, mask)
    torch.testing.assert_close(packed, padded, atol=1e-6, rtol=1e-5)
    torch.testing.assert_close(packed[counts == 0], net(s[counts == 0], h[counts == 0, :1], mask[counts == 0, :1]),
                               atol=1e-6, rtol=1e-5)  # no human: the empty crowd's value
    for a, b in zip(torch.autograd.grad(packed.square().sum(), list(net.parameters())),
                    torch.autograd.grad(padded.square().sum(), list(net.parameters()))):
        torch.testing.assert_close(a, b, atol=1e-5, rtol=1e-4)
    # one more human changes the packed value as it changes the padded one
    more = mask.clone()
    more[1, 5] = True
    torch.testing.assert_close(net.forward_packed(s, h, more), net(s, h, more), atol=1e-6, rtol=1e-5)
    assert not torch.allclose(net.forward_packed(s, h, more)[1], packed[1])


def test_packed_forward_under_bf16_autocast_equals_the_padded_one():
    """bf16_learning with pack_humans: the packed pass runs forward and backward under autocast."""
    torch.manual_seed(6)
    net = ValueNetwork(human_dim=9)
    counts = torch.tensor([20, 0, 7, 13])
    mask = torch.arange(20)[None] < counts[:, None]
    s, h = torch.randn(4, 6), torch.randn(4, 20, 9)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        packed, padded = net.forward_packed(s, h, mask).float(), net(s, h, mask).float()
    torch.testing.assert_close(packed, padded, atol=0.05, rtol=0.02)
    grads = torch.autograd.grad(packed.sum(), list(net.parameters()))
    assert all(torch.isfinite(g).all() for g in grads) and any(g.abs().sum() > 0 for g in grads)
