"""One pipeline per command, named as the command: ingest, synth_dataset, features, train,
evaluate, fuse, synth_controller, energy, simulate, simulate_chart.

A stage reads its inputs through io/, computes with core/ and features/, writes through
io/ and returns a small result object the CLI prints. Helpers two stages share live in
:mod:`terrainctl.stages._inputs`, so stages do not import each other sideways.

May import: core/, features/, io/, synthetic/, :mod:`terrainctl.errors`,
:mod:`terrainctl.execution`. Never cli/.
"""
