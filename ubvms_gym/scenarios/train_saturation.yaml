description: 'Flipper-saturation stress: a steady current of [0.6, 0.75] m/s in a random direction, close
  to what the flippers can hold (holding 0.8 m/s in sway needs 24 N of the 28 N capacity) (train split).'
suite: train
disturbances:
- channel: kinematic
  type: constant
  axis: xy
  direction:
  - -3.141592653589793
  - 3.141592653589793
  magnitude:
  - 0.6
  - 0.75
