"""Stage 5, the virtual machine: a machine with known errors and a virtual tracker.

- ``simulate``: a virtual 3-PRRU machine with geometric errors the model did not generate
  (perturbed joint axes), measured by a tracker with real noise and visibility
- ``screws``: the simulator's screw and rigid-motion helpers
- ``probe``: the virtual tracker's 6-D probe orientations, with noise
- ``base_again``: the base references measured again at the end (a drifting tracker)
- ``truth``: the truth YAML of a virtual machine, written and read back
- ``study``: the paper's U-joint question by Monte Carlo
- ``demo``: the whole workflow on the sample robot, command by command

Builds on every stage below it; only the cli and the API are above.
"""
