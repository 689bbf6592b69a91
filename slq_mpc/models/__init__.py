"""slq_mpc.models"""
