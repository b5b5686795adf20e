"""One flat tensor behind all of a network's parameters and gradients, so that Adam and Polyak averaging are one
kernel per step each, not one per parameter tensor.

On the CPU, ``torch.optim.Adam(foreach=True)`` and ``torch._foreach_*`` still launch one kernel per tensor and per
operation: for the islands' networks (8 to 12 small tensors each, stepped thousands of times per run) the
optimizer's step cost as much as the backward pass. :func:`flatten_parameters` re-seats every parameter of
``modules`` as a view into one contiguous tensor, and every gradient as a view into one contiguous gradient; the
optimizer then steps the flat tensor::

    flat = flatten_parameters(encoder, decoder)
    optimizer = torch.optim.Adam([flat], lr=1e-3)
    ...
    zero_grad(flat)        # not optimizer.zero_grad(): the gradients must stay views, not be set to None
    loss.backward()        # autograd accumulates into the views, i.e. into flat.grad
    optimizer.step()

Adam and ``lerp_`` are element-wise, so stepping the flat tensor computes bit for bit what stepping each
parameter computes (``tests/moiim/test_flat_parameters.py`` checks it against per-tensor Adam, on DDPG's pattern of
two networks, and against per-tensor ``lerp_``; a seeded MOI-IM run is the same run with and without it).
"""

from __future__ import annotations

import torch
from torch import nn


def flatten_parameters(*modules: nn.Module) -> nn.Parameter:
    """Re-seat the parameters of ``modules`` (in ``parameters()`` order, the order of
    ``torch.nn.utils.parameters_to_vector``) and their gradients as views into one flat parameter, returned; its
    ``grad`` is their gradients, zeroed."""
    params = [p for module in modules for p in module.parameters()]
    flat = nn.Parameter(torch.cat([p.detach().reshape(-1) for p in params]))
    flat.grad = torch.zeros_like(flat)
    offset = 0
    for p in params:
        n = p.numel()
        p.data = flat.data[offset:offset + n].view_as(p)
        p.grad = flat.grad[offset:offset + n].view_as(p)
        offset += n
    return flat


def zero_grad(flat: nn.Parameter) -> None:
    """Zero the gradients of a :func:`flatten_parameters` tensor in place, keeping the parameters' views."""
    flat.grad.zero_()
