# Sample 3-PRRU manipulator (every key is described in the README). Lengths mm, angles deg.
name: demo
geometry: {base_radius: 200.0, platform_radius: 150.0, link1: 250.0, link2: 40.0, reference_height: 400.0}
limits:   {actuator: [20.0, 280.0], z: [360.0, 440.0], tilt: 15.0}
targets:          {T1: [50.0, 86.6025, 30.0], T2: [-100.0, 0.0, 30.0], T3: [50.0, -86.6025, 30.0]}   # in {B}, mm
base_references:  {A1: [300.0, 0.0, 0.0], A2: [-150.0, 259.8076, 0.0], A3: [-150.0, -259.8076, 0.0]} # in {A}, mm
