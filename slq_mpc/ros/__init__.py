"""slq_mpc.ros"""
