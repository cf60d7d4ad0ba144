"""Start the emulated SH-60 rotor (``rotor_sim_node``) and its HUMS (``hums_node``).

    ros2 launch sh60_rotor sim_and_hums.launch.py
    ros2 launch sh60_rotor sim_and_hums.launch.py fault:=track_split fault_blade:=2
    ros2 launch sh60_rotor sim_and_hums.launch.py fault:=friction_lag_hinge \
        fault_blade:=3 fault_magnitude:=150.0 sensors:=noisy_sensors
    ros2 launch sh60_rotor sim_and_hums.launch.py real_time_factor:=4.0 namespace:=bench
    ros2 launch sh60_rotor sim_and_hums.launch.py mission:=training_flight
    ros2 launch sh60_rotor sim_and_hums.launch.py --show-args

Arguments (the XML twin, ``sim_and_hums.launch.xml``, declares the same ones):

* ``fault`` -- a fault kind of ``rotor_sim`` (``faults`` parameter, README) or ``none``;
* ``fault_blade`` -- its blade, 1..4; for ``track_split`` (two opposite blades) the pair
  containing it: 1 or 3 -> ``[1, 3]``, 2 or 4 -> ``[2, 4]``;
* ``fault_magnitude`` -- in the kind's unit, or ``default`` (the paper's value);
* ``sensors`` -- sensor profile ``config/params_<sensors>.yaml``: ``healthy`` (clean),
  ``noisy_sensors``, ``dataset_sensors``;
* ``real_time_factor`` -- simulated seconds per wall second; anything but 1 runs in
  simulated time (the sim publishes ``/clock``, both nodes use it);
* ``use_sim_time`` -- simulated time at ``real_time_factor`` 1 too;
* ``namespace`` -- of both nodes (node names and services; topics stay absolute:
  ``/rotor/...``, ``/diagnostics``);
* ``aggregator`` -- ``true`` also starts ``diagnostic_aggregator``'s ``aggregator_node`` with
  ``config/diagnostic_aggregator.yaml`` (``/diagnostics_agg``, what ``rqt_robot_monitor``
  reads) where that package is installed;
* ``hums_baseline`` -- the HUMS's undamaged reference: ``auto`` (``model`` when a fault
  is injected at start, as the model judges from the first window; else ``model+learn``,
  which learns the rotor but refuses a learned baseline that already holds a fault),
  ``model+learn``, ``learn``, ``model`` or a baseline JSON path;
* ``mission`` -- a mission the sim flies (an installed name such as ``training_flight``
  or a mission file; the sim's ``mission`` parameter, docs/usage.md); ``''`` = none.

Clear a fault while running: ``ros2 service call /rotor_sim_node/clear_faults
std_srvs/srv/Trigger`` or ``ros2 param set /rotor_sim_node faults "['']"``.

How the values reach the nodes: the arguments are read in an ``OpaqueFunction`` and the
parameters built as plain Python values (:func:`sim_parameters`, :func:`hums_parameters`),
so ``faults`` is a real list of strings. Writing ``'faults': [LaunchConfiguration('fault')]``
instead is the known pitfall: launch_ros joins a list holding a substitution into ONE
string (the sim then gets a STRING where it declares a STRING_ARRAY and exits 2). The
substitution-only spelling that does give a string array is
``ParameterValue(LaunchConfiguration('faults'), value_type=typing.List[str])`` with a YAML
list as the argument (``faults:="[track_split]"``); ``value_type`` must be the typing
form, launch refuses a plain ``list``. The sensor profile file is read here too and merged
into the parameter dict (its top-level key is ``/**/rotor_sim_node``, which rcl applies
under any ``namespace`` too; merging here also lets a launch argument override it).

The helpers below need no ``launch`` import, so the tests check them without launch.
"""
from __future__ import annotations

import os

# a node's exit ends the launch (an error exit fails it: ros2 launch exits 1)
from rotor_sim.ros.launch_support import NodeFailed, stop_launch  # noqa: F401

PACKAGE = "sh60_rotor"
SIM_EXECUTABLE = "rotor_sim_node"
HUMS_EXECUTABLE = "hums_node"
SIM_NODE_NAME = "rotor_sim_node"
HUMS_NODE_NAME = "hums_node"
N_BLADES = 4
#: the "no faults" entry of the sim's ``faults`` string array (``[]`` cannot be typed)
NO_FAULT = "none"
SENSOR_PROFILES = ("healthy", "noisy_sensors", "dataset_sensors")

#: (name, default, description) of every launch argument
ARGUMENTS = (
    ("fault", NO_FAULT,
     "fault kind to inject (a rotor_sim fault kind, e.g. track_split, torsion_crack, "
     "friction_lag_hinge) or 'none'"),
    ("fault_blade", "1",
     "blade carrying the fault, 1..4 (track_split: the opposite pair holding it, "
     "1/3 -> [1, 3], 2/4 -> [2, 4])"),
    ("fault_magnitude", "default",
     "fault magnitude in the kind's unit, or 'default' (the paper's value)"),
    ("sensors", "healthy",
     "sensor profile config/params_<sensors>.yaml: " + ", ".join(SENSOR_PROFILES)),
    ("real_time_factor", "1.0",
     "simulated seconds per wall second; != 1 runs both nodes in simulated time "
     "(the sim publishes /clock)"),
    ("use_sim_time", "false",
     "run both nodes in simulated time (/clock from the sim) also at real_time_factor 1"),
    ("namespace", "",
     "namespace of both nodes (topics stay absolute: /rotor/..., /diagnostics)"),
    ("hums_baseline", "auto",
     "HUMS baseline: auto (model when a fault is injected at start, else model+learn), "
     "model+learn, learn, model or a baseline JSON path"),
    ("mission", "",
     "mission the sim flies: an installed mission name (e.g. training_flight; "
     "docs/usage.md lists them) or a mission file; '' = none"),
    ("aggregator", "false",
     "also start diagnostic_aggregator's aggregator_node with config/diagnostic_aggregator.yaml "
     "(/diagnostics_agg, for rqt_robot_monitor) where that package is installed"),
)


def _bool(name: str, text: str) -> bool:
    t = str(text).strip().lower()
    if t in ("true", "1", "yes", "on"):
        return True
    if t in ("false", "0", "no", "off", ""):
        return False
    raise ValueError(f"launch argument {name} must be true or false, got {text!r}")


def _float(name: str, text: str) -> float:
    try:
        return float(text)
    except (TypeError, ValueError):
        raise ValueError(f"launch argument {name} must be a number, got {text!r}") from None


def sim_time(args: dict) -> bool:
    """Whether the pair runs in simulated time (explicitly, or because rtf != 1)."""
    return (_bool("use_sim_time", args["use_sim_time"])
            or _float("real_time_factor", args["real_time_factor"]) != 1.0)


def fault_parameters(fault: str, blade: str, magnitude: str) -> dict:
    """The sim's fault parameters for one kind (``{'faults': ['none']}`` for none).

    The kind itself is validated by the sim (it exits 2 naming the valid kinds)."""
    kind = str(fault).strip()
    if kind in ("", NO_FAULT):
        return {"faults": [NO_FAULT]}
    try:
        b = int(str(blade).strip())
    except ValueError:
        b = 0
    if not 1 <= b <= N_BLADES:
        raise ValueError(f"launch argument fault_blade must be a blade 1..{N_BLADES}, "
                         f"got {blade!r}")
    params: dict = {"faults": [kind]}
    if kind == "track_split":
        params["track_split.blades"] = sorted([b, (b + 1) % N_BLADES + 1])
    else:
        params[f"{kind}.blade"] = b
    mag = str(magnitude).strip()
    if mag not in ("", "default"):
        params[f"{kind}.magnitude"] = _float("fault_magnitude", mag)
    return params


def profile_path(share_dir: str, sensors: str) -> str:
    name = str(sensors).strip()
    if name not in SENSOR_PROFILES:
        raise ValueError(f"launch argument sensors must be one of "
                         f"{', '.join(SENSOR_PROFILES)}, got {sensors!r}")
    return os.path.join(share_dir, "config", f"params_{name}.yaml")


def profile_parameters(path: str) -> dict:
    """The ``rotor_sim_node`` parameters of a profile file (empty lists left out: launch
    cannot pass them, and the fault parameters are set by this file anyway)."""
    import yaml
    with open(path, encoding="utf-8") as f:
        doc = yaml.safe_load(f) or {}
    params: dict = {}
    for key in ("/**", SIM_NODE_NAME, f"/{SIM_NODE_NAME}", f"/**/{SIM_NODE_NAME}"):
        params.update(((doc.get(key) or {}).get("ros__parameters")) or {})
    return {k: v for k, v in params.items() if not (isinstance(v, list) and not v)}


def sim_parameters(args: dict, share_dir: str) -> dict:
    """Every parameter of ``rotor_sim_node`` set by this launch file."""
    params = profile_parameters(profile_path(share_dir, args["sensors"]))
    st = sim_time(args)
    params.update({
        "real_time_factor": _float("real_time_factor", args["real_time_factor"]),
        "publish_clock": st,
        "mission": str(args["mission"]).strip(),
    })
    params.update(fault_parameters(args["fault"], args["fault_blade"],
                                   args["fault_magnitude"]))
    return params


def hums_baseline(args: dict) -> str:
    """``model`` for ``auto`` with a fault injected at start (judged from the first
    window), ``model+learn`` for ``auto`` otherwise."""
    b = str(args["hums_baseline"]).strip()
    if b == "auto":
        return "model+learn" if str(args["fault"]).strip() in ("", NO_FAULT) else "model"
    return b


def hums_parameters(args: dict) -> dict:
    """Every parameter of ``hums_node`` set by this launch file."""
    return {"use_sim_time": sim_time(args), "baseline": hums_baseline(args)}


#: the analyzers' package and executable, and the node name its parameter file is keyed by
AGGREGATOR_PACKAGE = "diagnostic_aggregator"
AGGREGATOR_EXECUTABLE = "aggregator_node"
AGGREGATOR_NODE_NAME = "analyzers"
AGGREGATOR_CONFIG = "diagnostic_aggregator.yaml"


def aggregator_actions(args: dict, share_dir: str, namespace: str) -> list:
    """``aggregator:=true``: diagnostic_aggregator's node with the package's analyzers where
    that package is installed (found in the ament index), else a log line saying so."""
    if not _bool("aggregator", args["aggregator"]):
        return []
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix
    from launch.actions import LogInfo
    from launch_ros.actions import Node
    try:
        get_package_prefix(AGGREGATOR_PACKAGE)
    except PackageNotFoundError:
        return [LogInfo(msg=f"aggregator:=true but {AGGREGATOR_PACKAGE} is not installed: "
                            "no /diagnostics_agg (rqt_robot_monitor shows nothing; "
                            "rqt_runtime_monitor reads /diagnostics)")]
    return [Node(package=AGGREGATOR_PACKAGE, executable=AGGREGATOR_EXECUTABLE,
                 name=AGGREGATOR_NODE_NAME, namespace=namespace, output="screen",
                 on_exit=stop_launch,
                 parameters=[os.path.join(share_dir, "config", AGGREGATOR_CONFIG)])]


def _launch_nodes(context, *_, **__):
    from ament_index_python.packages import get_package_share_directory
    from launch_ros.actions import Node

    args = {name: context.launch_configurations.get(name, default)
            for name, default, _ in ARGUMENTS}
    share = get_package_share_directory(PACKAGE)
    ns = args["namespace"].strip()
    return aggregator_actions(args, share, ns) + [
        Node(package=PACKAGE, executable=SIM_EXECUTABLE, name=SIM_NODE_NAME, namespace=ns,
             output="screen", emulate_tty=True, on_exit=stop_launch,
             parameters=[sim_parameters(args, share)]),
        Node(package=PACKAGE, executable=HUMS_EXECUTABLE, name=HUMS_NODE_NAME, namespace=ns,
             output="screen", emulate_tty=True, on_exit=stop_launch,
             parameters=[hums_parameters(args)]),
    ]


def generate_launch_description():
    from launch.actions import DeclareLaunchArgument, OpaqueFunction

    from launch import LaunchDescription

    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=default, description=description)
         for name, default, description in ARGUMENTS]
        + [OpaqueFunction(function=_launch_nodes)])
