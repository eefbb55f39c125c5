description: 'Flipper-saturation stress: a steady current of 0.45-0.6 m/s in a random direction, close
  to what the flippers can hold: along a body diagonal only two flippers push, 20 N in all, and holding
  0.65 m/s there takes 18 N (train split).'
suite: train
disturbances:
- channel: kinematic
  type: constant
  axis: xy
  direction:
  - -3.141592653589793
  - 3.141592653589793
  magnitude:
  - 0.45
  - 0.6
