"""Publishing: checkpoints and datasets pushed to the local hub or the Hugging Face Hub (`hub`),
the model card (`model_card`) and the model zoo shipped with the package (`zoo/`)."""
