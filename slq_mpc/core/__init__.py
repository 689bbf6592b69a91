"""ROS-free solver core: problem definition, Constrained SLQ, policy."""
