"""``UBVMS-Intervention-v0``: hold station while the paper's 4-DOF arm reaches, a physical disturbance."""

from __future__ import annotations

from typing import ClassVar

from ubvms_gym.envs.station import OBS_NAMES, UBVMSStationEnv
from ubvms_gym.tasks.intervention import LAYOUT

#: Names of the intervention observation's columns after the station's 15 (``tasks.intervention``).
ARM_OBS_NAMES: tuple[str, ...] = LAYOUT.names[len(OBS_NAMES) :]
INTERVENTION_OBS_NAMES: tuple[str, ...] = LAYOUT.names


class UBVMSInterventionEnv(UBVMSStationEnv):
    """Station keeping of the paper's vehicle-manipulator system while its arm performs reaches.

    ## Description
    The station env's vehicle, flippers, disturbances, actions and reward, with the 4-DOF arm at the
    front (``ubvms_gym.sim.arm``, docs/manipulator.md) moving through a sequence of minimum-jerk
    reaches drawn per episode (``manipulator=``; ``ubvms_gym.sim.manipulation``), optionally
    grasping a payload. The arm's joints are prescribed (its servo loop is stiff); its reaction,
    the shift of the composite inertia, the links' added mass and drag and the payload enter the
    vehicle's dynamics inside the kernel's RK4. To a controller on the nominal vehicle model it is a
    lumped, unmodelled disturbance.

    ## Action Space
    As ``UBVMS-Station-v0`` (``action_mode="flipper"``: 16 values; ``"wrench"``: 3).

    ## Observation Space
    ``Box(low, high, (24,), float32)``, bounded as the station's (``observation_bounds``; the arm's
    columns float32's largest finite value):

    | index | name | unit | frame |
    |-------|------|------|-------|
    | 0-14 | the station observation | | |
    | 15-17 | joint angles q1 (yaw), q2 (shoulder pitch), q3 (elbow pitch) | rad | arm |
    | 18-20 | their rates | rad/s | arm |
    | 21-23 | the current reach's target q1-q3 (during a pause or before the first reach the next one's; after the last, the last's) | rad | arm |

    The joints are the prescribed, true ones (no sensor disturbance applies to them). q4, the wrist
    roll, moves nothing in the plane and is not shown.

    ## Rewards, Starting State, Episode End
    As ``UBVMS-Station-v0``. The arm starts stowed and still.

    ## Info
    The station's keys, plus ``arm_wrench`` (3,): the arm's wrench on the vehicle relative to the
    nominal model, ``w = M0 (nu' - nu0')``, its RK4-weighted mean over the step (body frame; N, N, N m;
    0 after a reset; a grasp's impulse is not in it), and ``system_com`` (2,): the centre of mass of
    vehicle, arm and held payload at the step's end (earth frame, m).

    ## Arguments
    The station's keywords, plus ``manipulator`` (a dict): ``reaches`` (per episode, 0-32, default
    4), ``targets`` (``[q1, q2, q3]`` rad, each a number or ``[low, high]``; default
    ``[[-1.2, 1.2], [-0.6, 0.4], [0, 1.2]]``), ``duration`` and ``pause`` (s, default ``[1, 3]`` and
    ``[0.5, 3]``, each at least 0.1 s and one control period), ``payload_probability`` (per
    episode, default 0), ``payload_mass`` (kg, default ``[0.5, 2]``, at most 1000), ``arm``
    (``ArmParams`` overrides within their physical bounds, ``ubvms_gym.sim.params.MAX_*``; its
    ``payload_mass`` must stay 0). Targets are within +-2 pi rad.

    ## Version History
    * v0: initial version.
    """

    TASK: ClassVar[str] = "intervention"
