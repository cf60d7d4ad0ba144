# diagnostic_aggregator analyzers for the sh60_rotor nodes: /diagnostics -> /diagnostics_agg,
# the tree rqt_robot_monitor shows. One group per node, matched by the status-name prefix
# "<node name>: " (status names follow diagnostic_updater, docs/ros_interface.md), which is
# removed in the tree: "SH-60 main rotor/HUMS/fault isolation". The devices of each group are
# the documented hardware ids: main_rotor, main_rotor/blade_<k>, main_rotor/sensors
# (rotor_sim_node, hums_node) and main_rotor/rtb (rtb_node).
#
# The prefixes are the default node names; a node renamed with __node:= needs its own prefix
# here. Start it with the launch argument aggregator:=true, or by hand:
#   ros2 run diagnostic_aggregator aggregator_node --ros-args --params-file \
#     $(ros2 pkg prefix sh60_rotor)/share/sh60_rotor/config/diagnostic_aggregator.yaml
# The section is the node name aggregator_node gives itself, "analyzers" (the launch files
# start it under that name): not /**, which would hand these keys to every node.
analyzers:
  ros__parameters:
    path: SH-60 main rotor
    pub_rate: 1.0
    rotor_sim:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Rotor simulator
      find_and_remove_prefix: ["rotor_sim_node: "]
      timeout: 5.0
    hums:
      type: diagnostic_aggregator/GenericAnalyzer
      path: HUMS
      find_and_remove_prefix: ["hums_node: "]
      timeout: 5.0
    rtb:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Track and balance
      find_and_remove_prefix: ["rtb_node: "]
      timeout: 5.0
