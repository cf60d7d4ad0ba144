<?xml version="1.0"?>
<!--
  The emulated SH-60 rotor (rotor_sim_node) and its HUMS (hums_node): the XML twin of
  sim_and_hums.launch.py, with the same arguments and defaults.

    ros2 launch sh60_rotor sim_and_hums.launch.xml
    ros2 launch sh60_rotor sim_and_hums.launch.xml fault:=torsion_crack fault_blade:=3 fault_magnitude:=0.5
    ros2 launch sh60_rotor sim_and_hums.launch.xml sensors:=noisy_sensors real_time_factor:=4.0
    ros2 launch sh60_rotor sim_and_hums.launch.xml mission:=training_flight

  Clear a fault while running:
    ros2 service call /rotor_sim_node/clear_faults std_srvs/srv/Trigger
    ros2 param set /rotor_sim_node faults "['']"

  How the fault gets in:
  * `faults` is a <param> whose value is a YAML list, "[$(var fault)]": launch_ros reads a
    <param> value by YAML rules, so it reaches the node as a STRING_ARRAY (the "no faults"
    entry is [none]; an empty [] cannot be typed).
  * The blade and magnitude parameter NAMES depend on the kind (<kind>.blade,
    track_split.blades, <kind>.magnitude); <param name> takes no substitutions, so they
    are passed as `-p name:=value` in ros_args, one substitution per argument. Three
    variants of the sim node, exactly one active: no fault / fault at the paper's
    magnitude / fault at fault_magnitude.
  * The sensor profile config/params_<sensors>.yaml is passed as a parameter file. Its
    top-level key is /**/rotor_sim_node, which rcl applies under any namespace.
-->
<launch>
  <arg name="fault" default="none"
       description="fault kind to inject (a rotor_sim fault kind, e.g. track_split, torsion_crack, friction_lag_hinge) or 'none'"/>
  <arg name="fault_blade" default="1"
       description="blade carrying the fault, 1..4 (track_split: the opposite pair holding it, 1/3 -> [1, 3], 2/4 -> [2, 4])"/>
  <arg name="fault_magnitude" default="default"
       description="fault magnitude in the kind's unit, or 'default' (the paper's value)"/>
  <arg name="sensors" default="healthy"
       description="sensor profile config/params_&lt;sensors&gt;.yaml: healthy, noisy_sensors, dataset_sensors"/>
  <arg name="real_time_factor" default="1.0"
       description="simulated seconds per wall second; != 1 runs both nodes in simulated time (the sim publishes /clock)"/>
  <arg name="use_sim_time" default="false"
       description="run both nodes in simulated time (/clock from the sim) also at real_time_factor 1"/>
  <arg name="namespace" default=""
       description="namespace of both nodes (topics stay absolute: /rotor/..., /diagnostics)"/>
  <arg name="hums_baseline" default="auto"
       description="HUMS baseline: auto (model when a fault is injected at start, else model+learn), model+learn, learn, model or a baseline JSON path"/>
  <arg name="mission" default=""
       description="mission the sim flies: an installed mission name (e.g. training_flight; docs/usage.md lists them) or a mission file; '' = none"/>
  <arg name="aggregator" default="false"
       description="also start diagnostic_aggregator's aggregator_node with config/diagnostic_aggregator.yaml (/diagnostics_agg, for rqt_robot_monitor) where that package is installed"/>

  <!-- simulated time: asked for, or implied by a real_time_factor other than 1 -->
  <let name="sim_time"
       value="$(eval &quot;'$(var use_sim_time)'.strip().lower() in ('true', '1', 'yes', 'on') or float('$(var real_time_factor)') != 1.0&quot;)"/>
  <let name="no_fault" value="$(eval &quot;'$(var fault)'.strip() in ('', 'none')&quot;)"/>
  <!-- a fault injected at start is judged against the model from the first window -->
  <let name="hums_baseline_value"
       value="$(eval &quot;('model+learn' if $(var no_fault) else 'model') if '$(var hums_baseline)'.strip() == 'auto' else '$(var hums_baseline)'.strip()&quot;)"/>
  <let name="default_magnitude" value="$(eval &quot;'$(var fault_magnitude)'.strip() in ('', 'default')&quot;)"/>
  <!-- the blade parameter of the kind, and its value (track_split: the opposite pair) -->
  <let name="blade_param"
       value="$(eval &quot;'track_split.blades' if '$(var fault)' == 'track_split' else '$(var fault).blade'&quot;)"/>
  <let name="blade_value"
       value="$(eval &quot;'[%d,%d]' % tuple(sorted([int('$(var fault_blade)'), (int('$(var fault_blade)') + 1) % 4 + 1])) if '$(var fault)' == 'track_split' else str(int('$(var fault_blade)'))&quot;)"/>

  <!-- rotor_sim_node, healthy rotor -->
  <node pkg="sh60_rotor" exec="rotor_sim_node" name="rotor_sim_node" namespace="$(var namespace)"
        output="screen" on_exit="shutdown" if="$(var no_fault)">
    <param from="$(find-pkg-share sh60_rotor)/config/params_$(var sensors).yaml"/>
    <param name="real_time_factor" value="$(eval &quot;float('$(var real_time_factor)')&quot;)"/>
    <param name="publish_clock" value="$(var sim_time)"/>
    <param name="mission" value="$(eval &quot;repr('$(var mission)'.strip())&quot;)"/>
    <param name="faults" value="[none]"/>
  </node>

  <!-- rotor_sim_node, one fault at the paper's magnitude -->
  <node pkg="sh60_rotor" exec="rotor_sim_node" name="rotor_sim_node" namespace="$(var namespace)"
        output="screen" on_exit="shutdown"
        if="$(eval &quot;not $(var no_fault) and $(var default_magnitude)&quot;)"
        ros_args="-p $(var blade_param):=$(var blade_value)">
    <param from="$(find-pkg-share sh60_rotor)/config/params_$(var sensors).yaml"/>
    <param name="real_time_factor" value="$(eval &quot;float('$(var real_time_factor)')&quot;)"/>
    <param name="publish_clock" value="$(var sim_time)"/>
    <param name="mission" value="$(eval &quot;repr('$(var mission)'.strip())&quot;)"/>
    <param name="faults" value="[$(var fault)]"/>
  </node>

  <!-- rotor_sim_node, one fault at fault_magnitude -->
  <node pkg="sh60_rotor" exec="rotor_sim_node" name="rotor_sim_node" namespace="$(var namespace)"
        output="screen" on_exit="shutdown"
        if="$(eval &quot;not $(var no_fault) and not $(var default_magnitude)&quot;)"
        ros_args="-p $(var blade_param):=$(var blade_value) -p $(var fault).magnitude:=$(eval &quot;repr(float('$(var fault_magnitude)'))&quot;)">
    <param from="$(find-pkg-share sh60_rotor)/config/params_$(var sensors).yaml"/>
    <param name="real_time_factor" value="$(eval &quot;float('$(var real_time_factor)')&quot;)"/>
    <param name="publish_clock" value="$(var sim_time)"/>
    <param name="mission" value="$(eval &quot;repr('$(var mission)'.strip())&quot;)"/>
    <param name="faults" value="[$(var fault)]"/>
  </node>

  <node pkg="sh60_rotor" exec="hums_node" name="hums_node" namespace="$(var namespace)"
        output="screen" on_exit="shutdown">
    <param name="use_sim_time" value="$(var sim_time)"/>
    <param name="baseline" value="$(var hums_baseline_value)"/>
  </node>

  <!-- aggregator:=true: /diagnostics_agg for rqt_robot_monitor (needs diagnostic_aggregator
       installed; the XML form cannot test for it, the Python file logs its absence) -->
  <node pkg="diagnostic_aggregator" exec="aggregator_node" name="analyzers"
        namespace="$(var namespace)" output="screen" on_exit="shutdown"
        if="$(var aggregator)">
    <param from="$(find-pkg-share sh60_rotor)/config/diagnostic_aggregator.yaml"/>
  </node>
</launch>
