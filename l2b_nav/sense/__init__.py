"""What the robot perceives: sensor model and people tracking (ROS-free)."""
