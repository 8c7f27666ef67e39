"""Stage 1, the model: the machine as robot.yaml describes it, and how it moves.

- ``robot``: robot.yaml → a checked :class:`~prrucal.model.robot.Robot` (geometry, limits,
  targets, base references, the tracker and its noise description)
- ``limb``: one P-R-R-R-R limb as a modified Denavit–Hartenberg chain; the parameter catalogue
- ``kinematics``: batch inverse and forward kinematics of any parameter vector
- ``closure``: the loop closure's small-matrix algebra with the batch on the last axis (fast)
- ``error_model``: parameter errors → platform and target errors (passive-joint elimination)
- ``orientation``: a 6-D probe's quaternions, rotation error and its exact Jacobians

Imports nothing above it: measurement, fit, plan, deliver, virtual and cli build on it.
"""
