"""Tracking: filters, sensor calibration and the cell geometry (fusion to come): frames from
the sources, cleaned and expressed in the cell frame G, for the recognizers."""
