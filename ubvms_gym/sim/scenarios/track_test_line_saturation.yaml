description: 'A straight line at 0.3 m/s in a random course against a steady current of 0.45 m/s in a
  random direction: near the flippers'' limit where they add up (test split).'
suite: track_test
task: track
duration: 20.0
reference:
  type: line
  speed: 0.3
  course:
  - -3.141592653589793
  - 3.141592653589793
disturbances:
- channel: kinematic
  type: constant
  axis: xy
  direction:
  - -3.141592653589793
  - 3.141592653589793
  magnitude: 0.45
