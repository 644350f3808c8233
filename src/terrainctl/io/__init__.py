"""File formats: log readers, decoders, canonical capture tables, dataset layouts.

Message classes of rosbags / mcap never leave this package: readers hand plain numpy
containers and rows to the rest of terrainctl.
"""
