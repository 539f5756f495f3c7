"""Model cards (model.json beside model.onnx) and the model registry; torch-free, for the trainer and inference."""

from neckhead.modelcard.card import (
    CARD_FILE,
    FORMAT,
    MODEL_CARD_SCHEMA,
    ONNX_FILE,
    ModelCardError,
    build_card,
    read_card,
    sha256_file,
    validate_card,
    verify_onnx,
    write_card,
)
from neckhead.modelcard.registry import ModelVersion, Registry, RegistryError

__all__ = [
    "CARD_FILE",
    "FORMAT",
    "MODEL_CARD_SCHEMA",
    "ONNX_FILE",
    "ModelCardError",
    "ModelVersion",
    "Registry",
    "RegistryError",
    "build_card",
    "read_card",
    "sha256_file",
    "validate_card",
    "verify_onnx",
    "write_card",
]
