"""SH-60 main-rotor aeroelastic analysis (numpy/scipy only, no ROS imports)."""
