"""Stage 3, the fit: identify the geometric errors from the measurements, and how well.

- ``identifiability``: which parameters a pose set determines, and what absorbs the others
- ``pivoted_qr``: column-pivoted QR in numpy (the order in which columns are determined)
- ``identify``: the iterative identification (TLS or LS), outliers, convergence
- ``state``: the iteration's state, and one step applied to it
- ``probe_rows``: a 6-D probe's orientation rows and mounting unknowns in the fit
- ``steps``: one solver step (TLS, LS, truncated, minimum norm) and a prior-less covariance
- ``base_noise``: variance components, the base references' noise in an unweighted fit
- ``limits``: what a calibration may hold, for the writer and every reader
- ``base_parameters``: what the data determine, as independent + Σ β·dependent
- ``result``: what an identification returns (estimate, statuses, statistics)
- ``diagnostics``: bias bounds, correlations, the prior check, a divergence's cause
- ``uncertainty``: first-order propagation of the covariance to poses and setpoints
- ``calibration``: the calibration YAML, written and read back against robot.yaml

Builds on the model and the measurement.
"""
