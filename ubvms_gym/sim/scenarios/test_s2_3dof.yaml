description: 'The paper''s S2 lifted to 3 DOF (test split): as s1_3dof but a sinusoidal current of amplitude
  0.5 m/s, frequency 0.07957747154594767 Hz, in a random direction, for the whole run.'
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
  type: sinusoid
  axis: xy
  direction:
  - -3.141592653589793
  - 3.141592653589793
  amplitude: 0.5
  frequency: 0.07957747154594767
  phase: 0.0
