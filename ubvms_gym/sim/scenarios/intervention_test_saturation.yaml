description: 'Fast reaches of 1 s with a 2 kg payload against a steady current of 0.4 m/s in a random direction:
  the arm''s reaction (up to 13 N) on top of holding the current, near the flippers'' limit (test split).'
suite: intervention_test
task: intervention
duration: 20.0
disturbances:
- channel: kinematic
  type: constant
  axis: xy
  direction:
  - -3.141592653589793
  - 3.141592653589793
  magnitude: 0.4
manipulator:
  reaches: 5
  duration: 1.0
  pause:
  - 0.5
  - 2.0
  payload_probability: 1.0
  payload_mass: 2.0
