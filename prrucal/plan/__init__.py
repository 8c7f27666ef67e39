"""Stage 4a, planning: before and while measuring.

- ``check``: what a robot.yaml means for a campaign (workspace, identifiability, base frame)
- ``plan``: optimal calibration poses the tracker can measure
- ``design``: the planner's linear system (per-pose rows, base references, prior)
- ``probes``: a 6-D probe's orientation rows in the planner's criterion
- ``optimal``: D- and I-optimal design on per-pose blocks of the identification matrix
- ``observability``: figures of a given pose set (O1, condition number)
- ``poses``: the ``ik`` and ``fk`` tables (mm, degrees), with uncertainties

Builds on the model, the measurement and the fit; never on deliver.
"""
