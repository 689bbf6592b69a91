"""Test run setup: DDS on loopback for every test process (unless the user chose)."""
import os

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
# The compiled-problem cache is shared between tests (and with the user's) by design;
# tests that need a clean cache set SLQ_MPC_CACHE themselves.
