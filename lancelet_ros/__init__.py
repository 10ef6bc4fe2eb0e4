"""lancelet_ros: the Lancelet micro AUV's onboard software on ROS 2, its plant, and the sim-to-real gap."""

__version__ = '0.1.0'
