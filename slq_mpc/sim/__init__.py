"""slq_mpc.sim"""
