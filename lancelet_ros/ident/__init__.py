"""System identification from trial logs (thesis chapter 4), ROS-free.

- parameters: vehicle-file numbers named by dotted key paths, set on the raw document;
- observe: the trial channels from simulated states (the sensors' own truth functions);
- replay: multiple-shooting replay of trial logs through the batch kernel;
- output_error: maximum-likelihood output error with the noise covariance estimated (4.1);
- prior: the geometry (empirical) estimate as a prior (4.2.2);
- least_squares: equation-error regression of vertical-plane derivatives (4.4);
- thruster_bench: duty-to-thrust curves from bench tests (3.4);
- vehicle_file: the vehicle file with identified values written in, comments kept.
"""
