"""The ROS wing of rotor_hums: ``hums_node`` and the in-process live pair. Only modules under
``ros/`` import rclpy or message packages (``test_package_layout`` enforces it by folder)."""
