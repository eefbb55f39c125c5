description: 'Gerono''s lemniscate of half-width [1.5, 2.0] m at a mean [0.15, 0.25] m/s with no disturbance
  and the nominal plant: the feedforward alone (test split).'
suite: track_test
task: track
duration: 20.0
reference:
  type: lemniscate
  size:
  - 1.5
  - 2.0
  speed:
  - 0.15
  - 0.25
  phase:
  - -3.141592653589793
  - 3.141592653589793
disturbances: []
