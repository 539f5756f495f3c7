"""Shared fixtures for the dataset-core tests: one real `tiny` dataset per session, copies to damage, memory://."""

from __future__ import annotations

import shutil
import uuid
from collections.abc import Iterator
from pathlib import Path

import fsspec
import pytest

from neckhead.biomech.model import NeckModel, builtin_model
from neckhead.biomech.statics import StaticsSettings
from neckhead.data import Storage
from neckhead.data.grid import GRIDS
from neckhead.datagen.core import JobSpec, ModelRef, prepare_output, serial_run


@pytest.fixture(scope="session")
def neck_model() -> NeckModel:
    return builtin_model()


@pytest.fixture(scope="session")
def tiny_spec(neck_model: NeckModel) -> JobSpec:
    return JobSpec(GRIDS["tiny"], ModelRef.of(neck_model, None, None, None), StaticsSettings())


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory: pytest.TempPathFactory, neck_model: NeckModel, tiny_spec: JobSpec) -> Path:
    """A complete dataset of the `tiny` grid on the built-in model. Read-only: damage a `dataset_copy` instead."""
    root = tmp_path_factory.mktemp("tiny-dataset") / "ds"
    storage = Storage(str(root))
    manifest, created = prepare_output(storage, tiny_spec, neck_model)
    assert created
    final = serial_run(storage, manifest, neck_model)
    assert final["status"] == "complete"
    return root


@pytest.fixture
def dataset_copy(tiny_dataset: Path, tmp_path: Path) -> Path:
    """A private copy of the tiny dataset that a test may modify."""
    dest = tmp_path / "copy"
    shutil.copytree(tiny_dataset, dest)
    return dest


@pytest.fixture
def memory_url() -> Iterator[str]:
    """A unique, empty location on fsspec's in-process memory filesystem, removed afterwards."""
    path = f"/neckhead-test-{uuid.uuid4().hex}"
    yield f"memory://{path}"
    fs = fsspec.filesystem("memory")
    if fs.exists(path):
        fs.rm(path, recursive=True)
