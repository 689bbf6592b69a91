"""slq_mpc.bench"""
