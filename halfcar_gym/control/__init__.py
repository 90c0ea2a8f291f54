"""Controller design: H-infinity with preview, mean-square-equivalent MR currents, NSGA-II weights, preview MPC."""
