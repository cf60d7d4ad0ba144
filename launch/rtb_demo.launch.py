"""Rotor track and balance live: ``rotor_sim_node``, ``hums_node`` and ``rtb_node``.

    ros2 launch sh60_rotor rtb_demo.launch.py
    ros2 launch sh60_rotor rtb_demo.launch.py real_time_factor:=4.0 regimes:=hover,mu_0.30

Then inject a mistrack or an imbalance through the sim's parameters (``faults``, or the
``rtb.*`` adjustments), fly the regimes by setting ``advance_ratio`` /
``thrust_coefficient_over_solidity``, and read ``rtb_node: rtb solution`` on
``/diagnostics`` (``ros2 topic echo /diagnostics``); ``rotor_rtb demo --use-running`` does
all of it against these nodes.

Arguments:

* ``real_time_factor`` -- simulated seconds per wall second (the sim publishes ``/clock``;
  the other two nodes follow it);
* ``regimes`` -- the RTB schedule, comma-separated (``rtb_node`` ``regimes``);
* ``revolutions_per_regime`` -- revolutions averaged in each regime.

The helpers below need no ``launch`` import, so the tests check them without launch.
"""
from __future__ import annotations

# a node's exit ends the launch (an error exit fails it: ros2 launch exits 1)
from rotor_sim.ros.launch_support import NodeFailed, stop_launch  # noqa: F401

PACKAGE = "sh60_rotor"
SIM_EXECUTABLE = "rotor_sim_node"
HUMS_EXECUTABLE = "hums_node"
RTB_EXECUTABLE = "rtb_node"
SIM_NODE_NAME = "rotor_sim_node"
HUMS_NODE_NAME = "hums_node"
RTB_NODE_NAME = "rtb_node"

#: (name, default, description) of every launch argument
ARGUMENTS = (
    ("real_time_factor", "10.0", "simulated seconds per wall second (simulated time)"),
    ("regimes", "ground,hover,mu_0.15,mu_0.30", "RTB regime schedule, comma-separated"),
    ("revolutions_per_regime", "8", "revolutions averaged in each regime"),
)


def sim_parameters(args: dict) -> dict:
    return {"publish_clock": True, "real_time_factor": float(args["real_time_factor"])}


def hums_parameters(args: dict) -> dict:
    return {"use_sim_time": True}


def rtb_parameters(args: dict) -> dict:
    return {"use_sim_time": True,
            "regimes": [r.strip() for r in args["regimes"].split(",") if r.strip()],
            "revolutions_per_regime": int(args["revolutions_per_regime"])}


def _launch_nodes(context, *_, **__):
    from launch_ros.actions import Node

    args = {name: context.launch_configurations.get(name, default)
            for name, default, _ in ARGUMENTS}
    return [
        Node(package=PACKAGE, executable=SIM_EXECUTABLE, name=SIM_NODE_NAME,
             output="screen", emulate_tty=True, on_exit=stop_launch,
             parameters=[sim_parameters(args)]),
        Node(package=PACKAGE, executable=HUMS_EXECUTABLE, name=HUMS_NODE_NAME,
             output="screen", emulate_tty=True, on_exit=stop_launch,
             parameters=[hums_parameters(args)]),
        Node(package=PACKAGE, executable=RTB_EXECUTABLE, name=RTB_NODE_NAME,
             output="screen", emulate_tty=True, on_exit=stop_launch,
             parameters=[rtb_parameters(args)]),
    ]


def generate_launch_description():
    from launch.actions import DeclareLaunchArgument, OpaqueFunction

    from launch import LaunchDescription
    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=default, description=desc)
         for name, default, desc in ARGUMENTS] + [OpaqueFunction(function=_launch_nodes)])
