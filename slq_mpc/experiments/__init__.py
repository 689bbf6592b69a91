"""Closed-loop experiments: scenarios, metrics, the node launcher, the demo and the soak."""
