"""Feature extractors of the three papers: pure functions over numpy arrays.

The registry (:mod:`terrainctl.features.registry`) lists them; :mod:`terrainctl.featurize`
runs them over captures.
"""
