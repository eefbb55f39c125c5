description: >-
  The paper's S2 (figures 6-8): as S1 but a sinusoidal current of amplitude 0.5 m/s on x for the
  whole run; the paper gives no frequency, 0.5 rad/s (0.0796 Hz) is assumed (SPEC section 7).
suite: paper
initial_pose: [0.0, 0.0, 0.0]
target_pose: [1.0, 0.0, 0.0]
duration: 12.0
disturbances:
  - {channel: kinematic, type: sinusoid, axis: x, amplitude: 0.5, frequency: 0.07957747154594767, phase: 0.0}
