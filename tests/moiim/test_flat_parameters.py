import copy
from functools import partial

import torch
from torch import nn

from moiim.flat_parameters import flatten_parameters, zero_grad


def mlp(seed: int, n_out: int = 3) -> nn.Sequential:
    torch.manual_seed(seed)
    return nn.Sequential(nn.Linear(23, 64), nn.ReLU(), nn.Linear(64, 64), nn.ReLU(), nn.Linear(64, n_out))


def test_parameters_become_views_of_one_tensor_in_parameters_to_vector_order():
    net = mlp(0)
    before = nn.utils.parameters_to_vector(net.parameters()).clone()
    flat = flatten_parameters(net)
    assert torch.equal(flat.detach(), before)
    with torch.no_grad():
        flat[-3:] = 7.0  # the last layer's bias, through the flat tensor
    assert torch.equal(net[-1].bias, torch.full((3,), 7.0))
    assert torch.equal(nn.utils.parameters_to_vector(net.parameters()), flat.detach())


def ddpg_pattern(actor: nn.Module, critic: nn.Module, zero_grads, steps) -> None:
    """50 steps of DDPG's pattern: the critic on its own loss, then the actor through the critic, which also fills
    the critic's gradients until its next zero_grad clears them."""
    g = torch.Generator().manual_seed(0)
    for _ in range(50):
        x = torch.randn(256, 23, generator=g)
        zero_grads[1]()
        critic(x).pow(2).mean().backward()
        steps[1]()
        zero_grads[0]()
        critic(torch.cat([x[:, :20], actor(x)], dim=1)).mean().backward()
        steps[0]()


def test_adam_on_the_flat_tensor_is_bit_identical_to_adam_per_parameter():
    reference, flat_nets = [mlp(1), mlp(2, 1)], [mlp(1), mlp(2, 1)]
    per_tensor = [torch.optim.Adam(net.parameters(), lr=1e-3, foreach=False) for net in reference]
    ddpg_pattern(*reference, [o.zero_grad for o in per_tensor], [o.step for o in per_tensor])
    flats = [flatten_parameters(net) for net in flat_nets]
    adams = [torch.optim.Adam([f], lr=1e-3) for f in flats]
    ddpg_pattern(*flat_nets, [partial(zero_grad, f) for f in flats], [o.step for o in adams])
    for a, b in zip(reference, flat_nets):
        assert all(torch.equal(p, q) for p, q in zip(a.parameters(), b.parameters()))


def test_polyak_on_the_flat_tensor_is_bit_identical_to_per_tensor_lerp():
    source, target = mlp(3), mlp(4)
    reference = copy.deepcopy(target)
    with torch.no_grad():
        torch._foreach_lerp_(list(reference.parameters()), list(source.parameters()), 0.005)
        flatten_parameters(target).lerp_(flatten_parameters(source), 0.005)
    assert all(torch.equal(p, q) for p, q in zip(reference.parameters(), target.parameters()))
