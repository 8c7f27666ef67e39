"""Stage 2, the measurement: what the tracker gives, read strictly, registered and weighted.

- ``tracker``: a tracker export (generic CSV, SpatialAnalyzer, …) joined with its setpoints
- ``sa_export``: SpatialAnalyzer's header-less point exports
- ``tables``: the project's CSV tables, read with located errors and written atomically
- ``units``: distances between measured points against robot.yaml's (the likely unit)
- ``measurements``: the measurement table as arrays
- ``registration``: the tracker-to-base transform from the base references; the drift check
- ``noise``: the tracker's spherical noise model, point covariances
- ``weights``: each measured point's covariance and whitening for the fit
- ``visibility``: which targets the tracker sees at a pose

Builds on the model only.
"""
