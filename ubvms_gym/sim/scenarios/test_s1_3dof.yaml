description: 'The paper''s S1 lifted to 3 DOF (test split): start at rest at the origin, target (1 m, 0.5
  m, 0.3 rad), a step current of 0.5 m/s in a random direction from 4.5 s for 4.0 s.'
suite: test
initial_pose:
- 0.0
- 0.0
- 0.0
target_pose:
- 1.0
- 0.5
- 0.3
duration: 12.0
disturbances:
- channel: kinematic
  type: step
  axis: xy
  direction:
  - -3.141592653589793
  - 3.141592653589793
  magnitude: 0.5
  start: 4.5
  duration: 4.0
