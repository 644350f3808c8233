"""Everything that touches a file: logs (io.logs), dataset layouts and manifests, the
canonical capture tables, feature tables, probability tables, model and controller files,
the synthetic log writer and the plots.

Message classes of rosbags / mcap never leave this package: readers hand plain numpy
containers and rows to the rest of terrainctl.

May import: core/ (the types it stores), features.inputs, synthetic.streams,
:mod:`terrainctl.errors`. Never stages/ or cli/.
"""
