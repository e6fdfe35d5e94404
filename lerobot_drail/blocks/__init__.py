"""Network building blocks: MLPs and the running normaliser (`nn`), the diffusion schedule and
denoiser (`diffusion`), the image networks (`vision`, `group_norm` + `kernels/`), the
optimiser presets (`optim`) and the feature helpers the configs read (`features`)."""
