description: 'Randomised training distribution over the whole disturbance schema (its own split, kept
  apart from the test suite): every type on every channel, each present with its own probability p per
  episode (an episode draws a random combination), currents of any direction up to about 0.6 m/s steady
  (a few combinations exceed what the flippers can hold along a body diagonal), masses and damping perturbed
  by up to 25%, and sensor noise, bias and drift.'
suite: train_wide
plant_perturbation: 0.25
disturbances:
- channel: kinematic
  type: constant
  axis: xy
  direction: [-3.141592653589793, 3.141592653589793]
  magnitude: [0.0, 0.6]
  p: 0.6
- channel: kinematic
  type: gauss_markov
  axis: xy
  direction: [-3.141592653589793, 3.141592653589793]
  mean: [0.0, 0.3]
  sigma: [0.0, 0.08]
  tau: [5.0, 40.0]
  p: 0.4
- channel: kinematic
  type: step
  axis: xy
  direction: [-3.141592653589793, 3.141592653589793]
  magnitude: [0.05, 0.35]
  start: [2.0, 14.0]
  duration: [2.0, 20.0]
  p: 0.3
- channel: kinematic
  type: sinusoid
  axis: xy
  direction: [-3.141592653589793, 3.141592653589793]
  amplitude: [0.0, 0.2]
  frequency: [0.02, 0.3]
  phase: [-3.141592653589793, 3.141592653589793]
  p: 0.3
- channel: kinematic
  type: impulse
  axis: xy
  direction: [-3.141592653589793, 3.141592653589793]
  magnitude: [0.05, 0.3]
  start: [2.0, 14.0]
  duration: [0.1, 1.0]
  p: 0.2
- channel: kinematic
  type: white_noise
  axis: xy
  direction: [-3.141592653589793, 3.141592653589793]
  sigma: [0.0, 0.05]
  p: 0.2
- channel: kinematic
  type: constant
  axis: psi
  magnitude: [-0.05, 0.05]
  p: 0.3
- channel: kinematic
  type: sinusoid
  axis: psi
  amplitude: [0.0, 0.05]
  frequency: [0.05, 0.3]
  phase: [-3.141592653589793, 3.141592653589793]
  p: 0.2
- channel: matched
  type: sinusoid
  axis: uv
  direction: [-3.141592653589793, 3.141592653589793]
  amplitude: [0.0, 5.0]
  frequency: [0.05, 0.5]
  phase: [-3.141592653589793, 3.141592653589793]
  p: 0.4
- channel: matched
  type: sinusoid
  axis: r
  amplitude: [0.0, 1.0]
  frequency: [0.05, 0.5]
  phase: [-3.141592653589793, 3.141592653589793]
  p: 0.3
- channel: matched
  type: constant
  axis: uv
  direction: [-3.141592653589793, 3.141592653589793]
  magnitude: [0.0, 3.0]
  p: 0.2
- channel: matched
  type: step
  axis: uv
  direction: [-3.141592653589793, 3.141592653589793]
  magnitude: [0.0, 5.0]
  start: [2.0, 14.0]
  duration: [1.0, 10.0]
  p: 0.3
- channel: matched
  type: impulse
  axis: uv
  direction: [-3.141592653589793, 3.141592653589793]
  magnitude: [1.0, 5.0]
  start: [2.0, 14.0]
  duration: [0.1, 0.5]
  p: 0.2
- channel: matched
  type: gauss_markov
  axis: uv
  direction: [-3.141592653589793, 3.141592653589793]
  mean: [0.0, 2.0]
  sigma: [0.0, 1.0]
  tau: [1.0, 10.0]
  p: 0.2
- channel: matched
  type: white_noise
  axis: u
  sigma: [0.0, 1.0]
  p: 0.2
- channel: matched
  type: white_noise
  axis: v
  sigma: [0.0, 1.0]
  p: 0.2
- channel: matched
  type: white_noise
  axis: r
  sigma: [0.0, 0.3]
  p: 0.2
- channel: observation
  type: white_noise
  axis: x
  sigma: [0.0, 0.02]
  p: 0.5
- channel: observation
  type: white_noise
  axis: y
  sigma: [0.0, 0.02]
  p: 0.5
- channel: observation
  type: white_noise
  axis: psi
  sigma: [0.0, 0.01]
  p: 0.5
- channel: observation
  type: white_noise
  axis: u
  sigma: [0.0, 0.01]
  p: 0.5
- channel: observation
  type: white_noise
  axis: v
  sigma: [0.0, 0.01]
  p: 0.5
- channel: observation
  type: white_noise
  axis: r
  sigma: [0.0, 0.01]
  p: 0.5
- channel: observation
  type: constant
  axis: x
  magnitude: [-0.03, 0.03]
  p: 0.2
- channel: observation
  type: constant
  axis: y
  magnitude: [-0.03, 0.03]
  p: 0.2
- channel: observation
  type: gauss_markov
  axis: psi
  mean: 0.0
  sigma: [0.0, 0.02]
  tau: [5.0, 30.0]
  p: 0.2
- channel: observation
  type: sinusoid
  axis: u
  amplitude: [0.0, 0.02]
  frequency: [0.1, 1.0]
  phase: [-3.141592653589793, 3.141592653589793]
  p: 0.1
- channel: observation
  type: step
  axis: x
  magnitude: [-0.1, 0.1]
  start: [2.0, 14.0]
  duration: [0.5, 3.0]
  p: 0.1
- channel: observation
  type: impulse
  axis: y
  magnitude: [-0.02, 0.02]
  start: [2.0, 14.0]
  duration: [0.05, 0.2]
  p: 0.1
