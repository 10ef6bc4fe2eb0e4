"""Sensor models (thesis 3.2.2): pressure ports, IMU, stand-in attitude sensor, the board."""
from lancelet_ros.sensors.channels import apply_channel_faults, trial_channels
from lancelet_ros.sensors.suite import SensorSuite

__all__ = ['SensorSuite', 'apply_channel_faults', 'trial_channels']
