"""The data farm: a Celery app whose thin tasks call `datagen.core`, and the coordinator behind `neckhead datagen`."""
