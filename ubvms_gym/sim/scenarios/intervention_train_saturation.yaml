description: 'Fast reaches of 1-1.5 s with a 1-2 kg payload against a steady current of 0.3-0.4 m/s in a random
  direction: the arm''s reaction (up to 13 N) on top of holding the current, near the flippers'' limit (train
  split).'
suite: intervention_train
task: intervention
duration: 20.0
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
manipulator:
  reaches: 4
  duration:
  - 1.0
  - 1.5
  pause:
  - 0.5
  - 3.0
  payload_probability: 1.0
  payload_mass:
  - 1.0
  - 2.0
