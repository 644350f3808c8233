"""terrainctl: terrain classifiers and a terrain-aware gait supervisor from robot sensor logs."""

__version__ = "0.1.0"

__all__ = ["__version__"]
