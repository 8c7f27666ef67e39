# Sample 3-PRRU manipulator (every key is described in docs/robot-yaml.md). Lengths mm, angles deg.
name: demo
geometry: {base_radius: 200.0, platform_radius: 150.0, link1: 250.0, link2: 40.0, reference_height: 400.0}
limits:   {actuator: [20.0, 280.0], z: [360.0, 440.0], tilt: 15.0}
targets:            # in {B}, mm; normal: the nest's axis in {B}, tilted towards the tracker
  T1: {position: [50.0, 86.6025, 30.0], normal: [0.85, 0.25, 0.47]}     # aimed above the beam
  T2: {position: [-100.0, 0.0, 30.0], normal: [0.93, 0.25, -0.27]}      # aimed below the beam
  T3: {position: [50.0, -86.6025, 30.0], normal: [0.9, 0.43, 0.1]}      # aimed at the tracker
base_references:  {BR1: [300.0, 0.0, 0.0], BR2: [-150.0, 259.8076, 0.0], BR3: [-150.0, -259.8076, 0.0]} # in {A}, mm
tracker:
  position: [2200.0, 600.0, 700.0]   # in {A}, mm: 2.3 m from the platform, 0.3 m above it
  acceptance_angle: 30.0             # SMR half-angle, deg
tolerances: {length: 0.5, angle: 2.0}   # 1-sigma manufacturing tolerance of every geometric parameter: mm, mrad (identify's prior)
