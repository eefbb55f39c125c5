description: >-
  The paper's S1 (figures 3-5): start at rest at the origin, target 1 m ahead on x, a constant
  mismatched current d = 0.5 m/s on x from 4.5 s to 8.5 s; 12 s long.
suite: paper
initial_pose: [0.0, 0.0, 0.0]
target_pose: [1.0, 0.0, 0.0]
duration: 12.0
disturbances:
  - {channel: kinematic, type: step, axis: x, magnitude: 0.5, start: 4.5, duration: 4.0}
