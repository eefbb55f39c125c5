"""``UBVMS-Track-v0``: follow a moving reference pose with the four-flipper vehicle, against currents."""

from __future__ import annotations

from typing import ClassVar

from ubvms_gym.envs.station import OBS_NAMES, UBVMSStationEnv
from ubvms_gym.sim import TaskConfig
from ubvms_gym.tasks.track import BASE_LAYOUT

#: Names of the track observation's columns after the station's 15 (``track_obs_names`` adds the look-ahead).
REFERENCE_OBS_NAMES: tuple[str, ...] = BASE_LAYOUT.names[len(OBS_NAMES) :]


def track_obs_names(config: TaskConfig) -> tuple[str, ...]:
    """Column names of the track observation of ``config`` (station names, then the reference's
    rate and acceleration, then ``look<k>_x``, ``look<k>_y``, ``look<k>_psi`` per look-ahead step k:
    ``config.layout.names``)."""
    return config.layout.names


class UBVMSTrackEnv(UBVMSStationEnv):
    """Trajectory tracking with the paper's underwater biomimetic vehicle-manipulator system (UBVMS).

    ## Description
    The station env's vehicle, flippers, disturbances and actions, with a moving target: the
    reference trajectory ``eta_d(t) = (x_d, y_d, psi_d)`` of ``reference=`` (``line``, ``circle``,
    ``lemniscate`` or ``waypoints``, heading along the path or fixed; docs/tracking.md). Its
    parameters may be ``[low, high]`` ranges, drawn per episode. The paper's law (eq. 9-11) is written
    for such a reference: the observation carries its rate and acceleration for the feedforward.

    ## Action Space
    As ``UBVMS-Station-v0`` (``action_mode="flipper"``: 16 values; ``"wrench"``: 3).

    ## Observation Space
    ``Box(low, high, (21 + 3 len(lookahead),), float32)``; 30 with the default ``lookahead=[5, 10, 20]``.
    Bounds (``ubvms_gym.envs.station.observation_bounds``): the wrapped angles psi, psi_d, e_psi and
    each ``look<k>_psi`` +-pi, every other column float32's largest finite value.

    | index | name | unit | frame |
    |-------|------|------|-------|
    | 0-14 | the station observation, with the target the reference's pose now (``psi_d`` wrapped) | | |
    | 15-17 | reference rate x_d', y_d', psi_d' | m/s, m/s, rad/s | earth |
    | 18-20 | reference acceleration x_d'', y_d'', psi_d'' | m/s^2, m/s^2, rad/s^2 | earth |
    | 21 + 3k, 22 + 3k | reference position ``lookahead[k]`` steps ahead, minus the measured position | m | body |
    | 23 + 3k | its heading minus the measured heading, wrapped | rad | |

    ## Rewards
    The station's, with the target the reference's pose at the step's end:
    ``r = -dt (w_pos min(|e_xy|^2, 25) + w_psi e_psi^2 + w_effort |tau_n|^2 + w_rate |dtau_n|^2)``.

    ## Starting State
    At rest, with the pose drawn as an offset from the reference's pose at t = 0: ``initial_pose``
    is that offset (earth frame, default x, y and psi each in [-0.2, 0.2] m or rad).

    ## Episode End
    As the station's: more than 5 m from the reference's current pose, or a diverged state,
    terminates; the TimeLimit (400 steps = 20 s) or a ``duration`` truncates.

    ## Info
    The station's keys; ``pose_error`` is the error to the reference's current pose.

    ## Arguments
    The station's keywords except ``target_pose``, plus ``reference`` (a dict, default
    ``{"type": "circle", "radius": 2.0, "speed": 0.2}``: the 2 m circle at 0.2 m/s about the origin)
    and ``lookahead`` (steps, at most 8, each in [1, 10000]). ``scenario`` takes the track scenarios
    (``task: track`` in their file).

    ## Version History
    * v0: initial version.
    """

    TASK: ClassVar[str] = "track"
