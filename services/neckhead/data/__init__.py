"""The dataset core: grids, the shard format, manifests, storage (fsspec) and the reader the trainer uses.

Framework-free (numpy and fsspec only): the Celery farm writes through it, the trainer reads through it.
"""

from neckhead.data.grid import GRIDS, GridError, GridSpec, ShardPlan, parse_grid
from neckhead.data.reader import Dataset, DatasetError
from neckhead.data.storage import Storage, StorageError

__all__ = [
    "GRIDS",
    "Dataset",
    "DatasetError",
    "GridError",
    "GridSpec",
    "ShardPlan",
    "Storage",
    "StorageError",
    "parse_grid",
]
