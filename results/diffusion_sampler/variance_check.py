"""Both ancestral-sampler variances on a Gaussian: N(0.5, 0.2^2) in 2-D, 4000 samples from the
exact noise predictor, seed 0, over the full 1000-step cosine chain and strided sub-chains.

python results/diffusion_sampler/variance_check.py
"""

import platform

import torch

from lerobot_drail.blocks.diffusion import (
    SAMPLING_VARIANCES,
    DiffusionSchedule,
    GaussianEpsilonOracle,
    ddpm_sample,
)

MU, SIGMA = 0.5, 0.2


torch.set_num_threads(1)
schedule = DiffusionSchedule(1000)
oracle, cond = GaussianEpsilonOracle(schedule, MU, SIGMA), torch.zeros(4000, 1)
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
