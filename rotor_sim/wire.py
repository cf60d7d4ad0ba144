"""The wire contract of the rotor graph, written once (no ROS imports).

Topic names and types, frame ids, joint names of the two JointState streams, node names,
``/diagnostics`` task names and hardware ids. The nodes, the bag tools, the HUMS, the
benchmarks and the tests import these; nothing else spells them.

Diagnostic status names follow ``diagnostic_updater``: ``"<node name>: <task>"`` (the node's
own name, so two instances renamed with ``__node:=`` are told apart); readers match a
status by its task with :func:`task_of`, so a renamed node and bags recorded before the
rename (``rotor_sim: ground truth``) read the same.
"""
from __future__ import annotations

# ---------------------------------------------------------------- nodes
SIM_NODE = "rotor_sim_node"
HUMS_NODE = "hums_node"
PACKAGE = "sh60_rotor"

# ---------------------------------------------------------------- topics (absolute)
HUB_WRENCH = "/rotor/hub_wrench"
TIP_STATE = "/rotor/blade_tip_state"
BLADE_LOADS = "/rotor/blade_loads"
DIAGNOSTICS = "/diagnostics"
CLOCK = "/clock"
#: the flight condition the sim streams, once per revolution (see the section below)
FLIGHT_CONDITION = "/rotor/flight_condition"

WRENCH_TYPE = "geometry_msgs/msg/WrenchStamped"
JOINT_STATE_TYPE = "sensor_msgs/msg/JointState"
DIAGNOSTIC_ARRAY_TYPE = "diagnostic_msgs/msg/DiagnosticArray"
CLOCK_TYPE = "rosgraph_msgs/msg/Clock"
VECTOR3_STAMPED_TYPE = "geometry_msgs/msg/Vector3Stamped"
FLIGHT_CONDITION_TYPE = VECTOR3_STAMPED_TYPE

#: the sim's data topics -> type (a bag must hold at least one of them)
ROTOR_TOPICS = {
    HUB_WRENCH: WRENCH_TYPE,
    TIP_STATE: JOINT_STATE_TYPE,
    BLADE_LOADS: JOINT_STATE_TYPE,
}
#: every topic the sim publishes with the data QoS (:data:`DATA_QOS_DEPTH`): the sample
#: streams and the flight condition (what a replay into a HUMS sends)
DATA_TOPICS = {**ROTOR_TOPICS, FLIGHT_CONDITION: FLIGHT_CONDITION_TYPE}
#: what ``rotor_record`` records by default
RECORD_TOPICS = {**DATA_TOPICS, DIAGNOSTICS: DIAGNOSTIC_ARRAY_TYPE, CLOCK: CLOCK_TYPE}

# ---------------------------------------------------------------- QoS (all reliable, volatile)
#: keep-last depth of the sim's data topics (:data:`DATA_TOPICS`). 3000 samples are 0.11 s
#: of stream at 100x real time (27 500 instants/s at 64 samples/rev) and 11 s at 1x: enough
#: for a reliable reader in another process to ride out a scheduling pause. With 100
#: (3.6 ms at 100x) a separate-process HUMS lost samples from 5x up on a 2-core machine.
DATA_QOS_DEPTH = 3000
#: keep-last depth of /diagnostics and /clock
STATUS_QOS_DEPTH = 10

# ---------------------------------------------------------------- frames
#: non-rotating hub frame of the WrenchStamped (REP-103: x forward, y left, z up)
HUB_FRAME = "rotor_hub"

# ---------------------------------------------------------------- flight condition
# ``/rotor/flight_condition`` (geometry_msgs/msg/Vector3Stamped), published by the sim once
# per revolution, stamped with the stamp of the revolution's first sample (whether that
# sample was kept or dropped), before that sample's data messages; the values are those of
# the configuration streamed from that sample on, so a flight-condition change shows at
# the revolution boundary where it switched in. The fields:
#
# * ``vector.x`` -- advance ratio mu (-): flight speed / tip speed;
# * ``vector.y`` -- thrust coefficient over solidity C_T/sigma (-);
# * ``vector.z`` -- rotor speed Omega (rad/s) at that first sample, the rotor-speed drift
#   included when the stream has one.
#
# Why this type: it is a standard stamped type (common_interfaces), so an air-data
# computer analogue (or ``ros2 topic pub``) can publish it and every stock tool can show,
# record and replay it, and nothing beyond the standard message packages is needed at run
# time. A custom message would have to be built with rosidl, which this package cannot do
# in its venv (``msg/`` holds record types for bags only) and must not need at run time.
FLIGHT_CONDITION_FIELDS = (("vector", "x", "advance_ratio", "-"),
                           ("vector", "y", "thrust_coefficient_over_solidity", "-"),
                           ("vector", "z", "rotor_speed", "rad/s"))
#: header.frame_id of the flight condition: the rotor whose condition it is (the
#: components are not a spatial vector; the advance ratio is along the hub frame's x)
FLIGHT_CONDITION_FRAME = HUB_FRAME

# ---------------------------------------------------------------- joint names
AZIMUTH_JOINT = "rotor/azimuth"
#: per-blade channels of /rotor/blade_tip_state (position m/rad, velocity m/s, rad/s)
TIP_CHANNELS = ("tip_flap", "tip_lag", "tip_twist")
#: per-blade channels of /rotor/blade_loads (effort N, N, N m)
LOAD_CHANNELS = ("pitch_link", "lag_damper", "flap_moment_15")
#: WrenchStamped field order of the hub columns
HUB_FIELDS = (("force", "x"), ("force", "y"), ("force", "z"),
              ("torque", "x"), ("torque", "y"), ("torque", "z"))


def blade_joint(blade: int, channel: str) -> str:
    """``blade_<k>/<channel>`` (``blade`` 1-based)."""
    return f"blade_{int(blade)}/{channel}"


def tip_joint_names(n_blades: int) -> list[str]:
    """Joint names of ``/rotor/blade_tip_state``: the azimuth, then per blade the tip
    channels, ``(1 + 3 n_blades,)``."""
    return [AZIMUTH_JOINT] + [blade_joint(k, c) for k in range(1, n_blades + 1)
                              for c in TIP_CHANNELS]


def load_joint_names(n_blades: int) -> list[str]:
    """Joint names of ``/rotor/blade_loads``, ``(3 n_blades,)``."""
    return [blade_joint(k, c) for k in range(1, n_blades + 1) for c in LOAD_CHANNELS]


# ---------------------------------------------------------------- /diagnostics
#: tasks of the sim
TASK_TRUTH = "ground truth"
TASK_SOLVER = "solver"
TASK_STREAM = "stream"
#: the sim's mission status (present only while the node flies a mission)
TASK_MISSION = "mission"
#: tasks of the HUMS
TASK_ISOLATION = "fault isolation"
TASK_TRACK = "track and balance"
TASK_DATA = "data"
#: the HUMS usage status (regime, flight hours, fatigue damage, exceedances)
TASK_USAGE = "usage"

#: keys of the sim's mission status, in order (plain values: numbers, names)
MISSION_KEYS = ("mission", "state", "segment_index", "segment_count", "segment_kind",
                "segment_regime", "mission_time_s", "mission_duration_s",
                "advance_ratio_target", "thrust_coefficient_over_solidity_target",
                "mission_faults")
#: values of the mission status's ``state``: flying the segments, then holding the last
#: segment's end condition
MISSION_FLYING = "flying"
MISSION_ENDED = "ended"


def task_blade(blade: int) -> str:
    """HUMS task of one blade's health."""
    return f"blade {int(blade)}"


def status_name(node_name: str, task: str) -> str:
    """``"<node name>: <task>"`` as diagnostic_updater names a status."""
    return f"{node_name}: {task}"


def task_of(name: str) -> str:
    """The task part of a status name (the whole name when it has no ``": "``)."""
    return name.split(": ", 1)[1] if ": " in name else name


#: hardware ids: the rotor as a whole (hub loads, solver, stream, isolation)
HW_ROTOR = "main_rotor"
#: the data acquisition (the HUMS inputs)
HW_SENSORS = "main_rotor/sensors"


def hw_blade(blade: int) -> str:
    """hardware_id of one blade."""
    return f"main_rotor/blade_{int(blade)}"
