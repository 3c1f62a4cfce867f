"""Monte Carlo localization on the control system's map: the thesis's MCL, AMCL, the sensor model."""
