"""The inference service: FastAPI + ONNX Runtime (no torch, no MuJoCo). `neckhead serve` runs it."""
