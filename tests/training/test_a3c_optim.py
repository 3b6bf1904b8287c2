"""Shared optimisers step exactly as torch's own, with their statistics in shared memory."""

import pytest
import torch

from hpsp.training.a3c.optim import SharedAdam, SharedRMSprop


def plain_rmsprop(params):
    return torch.optim.RMSprop(params, lr=1e-3, alpha=0.99, eps=1e-5)


@pytest.mark.parametrize(
    ("shared", "plain"),
    [
        (lambda p: SharedRMSprop(p, lr=1e-3), plain_rmsprop),
        (lambda p: SharedAdam(p, lr=1e-3), lambda p: torch.optim.Adam(p, lr=1e-3, eps=1e-5)),
        (
            lambda p: SharedAdam(p, lr=1e-3, fused=False),
            lambda p: torch.optim.Adam(p, lr=1e-3, eps=1e-5),
        ),
    ],
)
def test_a_shared_optimiser_steps_like_torchs_and_keeps_its_state_shared(shared, plain):
    torch.manual_seed(0)
    a = torch.nn.Linear(4, 3)
    b = torch.nn.Linear(4, 3)
    b.load_state_dict(a.state_dict())
    opt_a, opt_b = shared(a.parameters()), plain(b.parameters())
    assert all(v.is_shared() for s in opt_a.state.values() for v in s.values())
    for k in range(5):
        x = torch.randn(8, 4, generator=torch.Generator().manual_seed(k))
        for net, opt in ((a, opt_a), (b, opt_b)):
            opt.zero_grad()
            net(x).pow(2).sum().backward()
            opt.step()
    for pa, pb in zip(a.parameters(), b.parameters(), strict=True):
        torch.testing.assert_close(pa, pb)
    assert all(v.is_shared() for s in opt_a.state.values() for v in s.values())


def test_the_learning_rate_rises_over_the_warmup_and_then_stays():
    from hpsp.training.a3c.optim import warmup_lr

    assert [warmup_lr(1e-3, u, 4) for u in range(6)] == pytest.approx(
        [2.5e-4, 5e-4, 7.5e-4, 1e-3, 1e-3, 1e-3]
    )
    assert warmup_lr(1e-3, 0, 0) == 1e-3


def test_adam_stays_fused_when_it_loads_a_state_saved_unfused():
    net = torch.nn.Linear(4, 3)
    unfused = SharedAdam(net.parameters(), lr=1e-3, fused=False)
    net(torch.ones(2, 4)).sum().backward()
    unfused.step()
    fused = SharedAdam(net.parameters(), lr=1e-3)
    fused.load_state_dict(unfused.state_dict())
    assert [g["fused"] for g in fused.param_groups] == [True]
    fused.step()  # the saved step counters suit the fused kernel
    assert all(float(s["step"]) == 2 for s in fused.state.values())
