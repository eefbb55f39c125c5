description: 'Model mismatch: vehicle masses and damping perturbed by up to 25% and the arm''s dry and added
  masses 1.3 times the nominal arm''s that the controllers use, with 5 minimum-jerk reaches of 1.2-2.5 s after
  pauses of 0.5-2 s, under a Gauss-Markov current (test split).'
suite: intervention_test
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
  - 0.1
  - 0.3
  sigma: 0.05
  tau: 20.0
plant_perturbation: 0.25
manipulator:
  reaches: 5
  duration:
  - 1.2
  - 2.5
  pause:
  - 0.5
  - 2.0
  arm:
    masses:
    - 0.78
    - 0.65
    - 0.52
    added_masses:
    - 0.507
    - 0.455
    - 0.26
