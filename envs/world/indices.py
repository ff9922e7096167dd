"""The World's state fields as plain indices into ``WorldState.real`` / ``WorldState.ints``, shared by the modules
that make up the World (``world``, ``interventions``, ``stepping``); private to this package.
"""

from .recorded import RECORDED_FIELDS
from .state import INT, REAL, REAL_FIELDS, BodyMode

_PX, _PY, _VX, _VY, _TH, _W = (REAL[k] for k in ("px", "py", "vx", "vy", "heading", "yaw_rate"))
_COS, _SIN = REAL["cos_h"], REAL["sin_h"]
_FX, _FY, _TAU, _DH = (REAL[k] for k in ("env_fx", "env_fy", "env_torque", "headway"))
_AX, _AY, _AL = REAL["ax"], REAL["ay"], REAL["yaw_accel"]
_TQ, _ST, _PHI = REAL["torque"], REAL["steer"], REAL["steer_term"]
_VG, _TMIN, _MAXEF = REAL["speed_goal"], REAL["min_torque"], REAL["max_env_force"]
_FF, _MAXFF = REAL["fault_force"], REAL["max_fault_force"]
_FVG, _FLG = REAL["speed_goal_frame"], REAL["lane_goal_frame"]
_MODE, _START, _LG = INT["mode"], INT["sim_start"], INT["lane_goal"]
_OSTART, _CUMLT, _LASTLT, _PRESENT = (INT[k] for k in ("outcome_start", "lane_transitions", "last_transition",
                                                        "present"))
_KG, _ROW, _SCHED = INT["keeps_gap"], INT["right_of_way"], INT["schedule"]
#: BodyMode values as plain ints for array comparisons (comparing with the IntEnum member is several times slower).
_CONTROLLED, _REMOVED = int(BodyMode.CONTROLLED), int(BodyMode.REMOVED)
#: Blocks of consecutive state fields a recorded body takes from its log (kinematics, accelerations) or sets to NaN
#: (controls), and the RecordedStates.values rows of the first two (a name missing from the log fails here).
_KINEMATICS, _ACCELERATIONS, _CONTROLS = slice(_PX, _W + 1), slice(_AX, _AL + 1), slice(_TQ, _PHI + 1)
_KINEMATICS_FROM_RECORD = [RECORDED_FIELDS.index(name) for name in REAL_FIELDS[_KINEMATICS]]
_ACCELERATIONS_FROM_RECORD = [RECORDED_FIELDS.index(name) for name in REAL_FIELDS[_ACCELERATIONS]]
