"""slq_mpc: Constrained SLQ receding-horizon planning and control for mobile manipulators."""
__version__ = '0.1.0'
