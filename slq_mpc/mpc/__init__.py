"""ROS-free runtime of the running system: planner, estimator, controller, input gates."""
