description: 'Station keeping from a drawn start while the arm makes 4 minimum-jerk reaches of 1-3 s after
  pauses of 0.5-3 s; no disturbance, nominal plant and arm: the arm''s reaction alone (train split).'
suite: intervention_train
task: intervention
duration: 20.0
disturbances: []
manipulator:
  reaches: 4
  duration:
  - 1.0
  - 3.0
  pause:
  - 0.5
  - 3.0
