"""The one cache folder terrainctl keeps beside what it writes: ``.terrainctl-cache/``.

``captures/`` holds a raw dataset ingested on the way (an ordinary captures folder, so a
re-run ingests only what changed) and ``features/`` the feature tables computed on the way
(reused while extractor, parameters and inputs are the same). Deleting the folder only
costs time. Older runs used ``.captures`` and ``.cache``; those folders are ignored.
"""

from __future__ import annotations

from pathlib import Path

CACHE_DIR = ".terrainctl-cache"


def cache_dir(beside: Path) -> Path:
    """The cache folder of outputs written in folder ``beside``."""
    return beside / CACHE_DIR


def captures_cache(cache: Path) -> Path:
    """Where a raw dataset is ingested inside ``cache``."""
    return cache / "captures"


def features_cache(cache: Path) -> Path:
    """Where feature tables computed on the way are kept inside ``cache``."""
    return cache / "features"
