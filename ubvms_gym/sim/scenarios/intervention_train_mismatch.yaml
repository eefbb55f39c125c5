description: 'Model mismatch: vehicle masses and damping perturbed by up to 25% and the arm''s dry and added
  masses 1.2 times the nominal arm''s that the controllers use, with 4 minimum-jerk reaches of 1-3 s after
  pauses of 0.5-3 s, under a Gauss-Markov current (train split).'
suite: intervention_train
task: intervention
duration: 20.0
disturbances:
- channel: kinematic
  type: gauss_markov
  axis: xy
  direction:
  - -3.141592653589793
  - 3.141592653589793
  mean:
  - 0.05
  - 0.25
  sigma: 0.05
  tau: 20.0
plant_perturbation: 0.25
manipulator:
  reaches: 4
  duration:
  - 1.0
  - 3.0
  pause:
  - 0.5
  - 3.0
  arm:
    masses:
    - 0.72
    - 0.6
    - 0.48
    added_masses:
    - 0.468
    - 0.42
    - 0.24
