"""The trainer: the paper's stacked denoising autoencoder, its baselines, the training loop, ONNX export."""
