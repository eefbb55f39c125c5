description: 'Gerono''s lemniscate of half-width [1.0, 2.5] m at a mean [0.1, 0.3] m/s with no disturbance
  and the nominal plant: the feedforward alone (train split).'
suite: track_train
task: track
duration: 20.0
reference:
  type: lemniscate
  size:
  - 1.0
  - 2.5
  speed:
  - 0.1
  - 0.3
  phase:
  - -3.141592653589793
  - 3.141592653589793
disturbances: []
