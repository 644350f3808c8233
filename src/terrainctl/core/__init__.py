"""The papers' mathematics and the learning core: pure numpy / scipy / scikit-learn.

Holds the estimators and their selection (models, model_selection, resampling, kernel_cv, hmm_meta,
calibration), metrics, the fusion rules, the gait-speed supervisor (supervisor) and its
Discrete Event System check (supervisor_des), the locomotion chart, the energy model, the
classifier streams and filters (simulation), a route's replay (replay), the distance it
walks (distance), the locomotion chart over a recorded route (chart_replay), and the
terrain names of the papers (terrains).

May import: :mod:`terrainctl.errors` and third-party libraries only. Never io/, stages/,
cli/, features/ or synthetic/: nothing here opens a file or names a command-line flag.
"""
