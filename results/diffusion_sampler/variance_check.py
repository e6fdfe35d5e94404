"""Both ancestral-sampler variances on a Gaussian: N(0.5, 0.2^2) in 2-D, 4000 samples from the
exact noise predictor, seed 0, over the full 1000-step cosine chain and strided sub-chains.

python results/diffusion_sampler/variance_check.py
"""

import platform

import torch

from lerobot_drail.blocks.diffusion import SAMPLING_VARIANCES, DiffusionSchedule, ddpm_sample

MU, SIGMA = 0.5, 0.2


class GaussianOracle(torch.nn.Module):
    """The exact epsilon predictor for N(MU, SIGMA^2) data."""

    data_dim = 2

    def __init__(self, schedule: DiffusionSchedule):
        super().__init__()
        self.schedule = schedule

    def forward(self, x_t, t, cond=None):
        abar = self.schedule.alphas_cumprod[t, None].double()
        var = abar * SIGMA**2 + 1 - abar
        return ((1 - abar).sqrt() * (x_t.double() - abar.sqrt() * MU) / var).to(x_t.dtype)


torch.set_num_threads(1)
schedule = DiffusionSchedule(1000)
oracle, cond = GaussianOracle(schedule), torch.zeros(4000, 1)
print(f"# {platform.processor() or platform.machine()}, torch {torch.__version__}; target std {SIGMA}")
for variance in SAMPLING_VARIANCES:
    for steps in (None, 50, 10):
        x = ddpm_sample(
            oracle,
            schedule,
            cond,
            sampling_steps=steps,
            variance=variance,
            generator=torch.Generator().manual_seed(0),
        )
        print(f"variance {variance:10s} steps {steps or 1000:4d}: mean {x.mean():.4f}, std {x.std():.4f}")
