description: 'Station keeping from a drawn start while the arm makes 5 minimum-jerk reaches of 1.2-2.5 s after
  pauses of 0.5-2 s; no disturbance, nominal plant and arm: the arm''s reaction alone (test split).'
suite: intervention_test
task: intervention
duration: 20.0
disturbances: []
manipulator:
  reaches: 5
  duration:
  - 1.2
  - 2.5
  pause:
  - 0.5
  - 2.0
