"""Command-line tools of rotor_hums (rclpy imported inside ``main``)."""
