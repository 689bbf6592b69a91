"""slq_mpc.bags"""
