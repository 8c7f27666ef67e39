"""Stage 2, the measurement: what the tracker gives, read strictly, registered and weighted.

- ``tracker``: a tracker export (generic CSV, SpatialAnalyzer, …) joined with its setpoints,
  the reading that fits the geometry kept
- ``layout``: every reading of an export (name fields, header or not)
- ``vendor``: vendors' header spellings (bracketed units, U(95), time, environment)
- ``encoding``: UTF-8, UTF-16 and cp1252 exports
- ``sa_export``: SpatialAnalyzer's header-less point exports
- ``assign``: points matched to poses and targets by position
- ``shape``: the rigid-shape check of every measured pose (off-shape targets flagged)
- ``geometry``: the geometry checks at import (handedness, nominal positions, limits)
- ``duplicates``: repeated shots refused, averaged or the last kept
- ``static``: the tracker's noise from a static run
- ``tables``: the project's CSV tables, read with located errors and written atomically
- ``orientation``: a 6-D probe's quaternion columns q0..q3, checked
- ``headers``: a CSV header matched to the known columns in any case
- ``notes``: a measurement table's leading ``# KEY: {JSON}`` lines
- ``units``: distances between measured points against robot.yaml's (the likely unit)
- ``measurements``: the measurement table as arrays
- ``registration``: the tracker-to-base transform from the base references, each set's fit
- ``drift``: the drift check between base-reference sets, judged against their noise
- ``noise``: the tracker's spherical noise model, point covariances
- ``weights``: each measured point's covariance and whitening for the fit
- ``visibility``: which targets the tracker sees at a pose

Builds on the model only.
"""
