import math

import pytest
import torch

from lerobot_drail.blocks.diffusion import DiffusionSchedule, TimeEmbeddedMLP, cosine_betas, denoising_loss
from lerobot_drail.blocks.nn import RunningMeanStd, flush_denormals_in_step


def test_running_mean_std_matches_batch_moments():
    torch.manual_seed(0)
    data = torch.randn(1000, 3, dtype=torch.float64) * torch.tensor([1.0, 2.0, 0.5]) + torch.tensor(
        [3.0, -1.0, 0.0]
    )
    rms = RunningMeanStd(3, epsilon=0.0)
    for chunk in data.split(37):
        rms.update(chunk)
    assert torch.allclose(rms.mean, data.mean(0), atol=1e-10)
    assert torch.allclose(rms.var, data.var(0, unbiased=False), atol=1e-10)
    assert rms.count.item() == pytest.approx(1000)
    normalized = rms.normalize(data.float())
    assert torch.allclose(normalized.mean(0), torch.zeros(3), atol=1e-4)
    assert torch.allclose(normalized.std(0, unbiased=False), torch.ones(3), atol=1e-4)


def test_running_mean_std_clips_and_freezes():
    rms = RunningMeanStd(1, clip=2.0)
    rms.update(torch.tensor([[0.0], [2.0]]))
    assert rms.normalize(torch.tensor([[100.0]])).item() == 2.0
    rms.frozen = True
    before = rms.mean.clone()
    rms.update(torch.tensor([[50.0]]))
    assert torch.equal(rms.mean, before)
    assert rms.scale(torch.tensor([2.0])).item() == pytest.approx(2.0 / math.sqrt(rms.var.item() + 1e-8))


def test_cosine_schedule():
    betas = cosine_betas(1000)
    assert betas.shape == (1000,)
    assert betas.min() >= 1e-4 and betas.max() <= 0.9999
    assert torch.all(betas[1:] >= betas[:-1])  # monotone for the cosine schedule
    s = 0.008
    f = lambda t: math.cos((t / 1000 + s) / (1 + s) * math.pi / 2) ** 2  # noqa: E731
    assert betas[500].item() == pytest.approx(1 - f(501) / f(500), rel=1e-6)
    schedule = DiffusionSchedule(1000)
    assert schedule.alphas_cumprod[0] > 0.99 and schedule.alphas_cumprod[-1] < 1e-3


def test_antithetic_timesteps():
    torch.manual_seed(0)
    schedule = DiffusionSchedule(1000)
    t = schedule.antithetic_timesteps(256)
    assert t.shape == (256,) and t.min() >= 0 and t.max() <= 999
    assert torch.equal(t[128:], 999 - t[:128])
    with pytest.raises(ValueError):
        schedule.antithetic_timesteps(7)


def test_denoiser_time_embedding_and_condition():
    torch.manual_seed(0)
    net = TimeEmbeddedMLP(data_dim=3, cond_dim=2, hidden_dims=[16, 16], num_steps=10)
    assert [e.weight.shape for e in net.time_embeddings] == [(10, 16), (10, 16)]
    assert net.hidden[0].in_features == 5
    x = torch.randn(4, 3)
    t = torch.tensor([0, 1, 2, 3])
    out_a = net(x, t, torch.ones(4, 2))
    out_b = net(x, t, torch.zeros(4, 2))
    out_c = net(x, t.flip(0), torch.ones(4, 2))
    assert out_a.shape == (4, 3)
    assert not torch.allclose(out_a, out_b)
    assert not torch.allclose(out_a, out_c)


def test_denoising_loss_is_per_sample_mse():
    torch.manual_seed(0)
    schedule = DiffusionSchedule(10)
    net = TimeEmbeddedMLP(3, 0, [8], num_steps=10)
    x0 = torch.randn(6, 3)
    t = torch.tensor([0, 3, 9, 2, 5, 7])
    noise = torch.randn(6, 3)
    loss = denoising_loss(net, schedule, x0, None, t=t, noise=noise)
    x_t = schedule.sqrt_alphas_cumprod[t, None] * x0 + schedule.sqrt_one_minus_alphas_cumprod[t, None] * noise
    expected = ((net(x_t, t) - noise) ** 2).mean(-1)
    assert torch.allclose(loss, expected)


def _is_denormal(x: torch.Tensor) -> torch.Tensor:
    return (x != 0) & (x.abs() < torch.finfo(x.dtype).tiny)


def test_optimizer_steps_flush_denormals_and_nothing_else():
    # Rows 1..7 of a timestep table get gradients once, then only row 0 does: plain Adam's first
    # moments of those rows decay through the denormal range, the flushing optimizer's never hold
    # a denormal, and the parameters agree.
    torch.manual_seed(0)
    plain_table = torch.nn.Embedding(8, 4)
    flushed_table = torch.nn.Embedding(8, 4)
    flushed_table.load_state_dict(plain_table.state_dict())
    plain = torch.optim.Adam(plain_table.parameters(), lr=1e-3, fused=True)
    flushed = flush_denormals_in_step(torch.optim.Adam(flushed_table.parameters(), lr=1e-3, fused=True))
    plain_saw_denormals = False
    for step in range(1100):
        rows = torch.arange(8) if step == 0 else torch.zeros(8, dtype=torch.long)
        target = torch.randn(8, 4)
        for table, optimizer in ((plain_table, plain), (flushed_table, flushed)):
            optimizer.zero_grad()
            (table(rows) - target).square().sum().backward()
            optimizer.step()
        plain_saw_denormals |= bool(_is_denormal(plain.state[plain_table.weight]["exp_avg"]).any())
        assert not _is_denormal(flushed.state[flushed_table.weight]["exp_avg"]).any()
    assert plain_saw_denormals
    torch.testing.assert_close(flushed_table.weight, plain_table.weight, rtol=0, atol=1e-6)
    # The flag is cleared after each step: ordinary arithmetic keeps denormals.
    assert (torch.tensor(1e-39) * 2).item() > 0
