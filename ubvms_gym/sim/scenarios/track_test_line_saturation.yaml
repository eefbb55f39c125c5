description: 'A straight line at 0.25 m/s in a random course against a steady current of 0.4 m/s in a
  random direction: where the two add up, near the flippers'' limit (holding 0.65 m/s along a body diagonal
  takes 18 of their 20 N) (test split).'
suite: track_test
task: track
duration: 20.0
reference:
  type: line
  speed: 0.25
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
  magnitude: 0.4
