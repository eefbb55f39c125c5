description: 'A straight line at 0.25 m/s in a random course against a steady current of [0.3, 0.4] m/s
  in a random direction: near the flippers'' limit where they add up (train split).'
suite: track_train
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
  magnitude:
  - 0.3
  - 0.4
