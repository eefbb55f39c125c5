description: 'Model mismatch: the true vehicle is heavier and less damped than the nominal model the
  controllers use (masses with added mass x1.6, linear damping x0.5), under a Gauss-Markov current
  (test split). A structured mismatch: a random one of up to 25% scored within 0.5% of
  test_gm_current for every entrant; this one moves them apart (docs/leaderboard.md).'
suite: test
plant:
  m1: 96.0
  m2: 120.0
  m6: 8.0
  d1: 12.5
  d2: 15.0
  d6: 2.0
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
