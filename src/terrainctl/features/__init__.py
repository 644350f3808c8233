"""Feature extractors of the three papers: pure functions over numpy arrays.

The registry (:mod:`terrainctl.features.registry`) lists them; :mod:`terrainctl.stages.features`
runs them over captures.

May import: core/ and :mod:`terrainctl.errors`. Never io/, stages/ or cli/.
"""
