"""Modular modeling (thesis chapter 5): the section library (sections), the lift and
normal-force axis systems (axes), composition into a vehicle file (compose) and the standard
reference model method (reference). ROS-free; docs/modular.md."""
