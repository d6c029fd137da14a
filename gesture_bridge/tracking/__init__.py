"""Tracking: filters, sensor calibration (and self-calibration of two hand sensors,
:mod:`.selfcal`), the cell geometry and the fusion of two hand sensors (:mod:`.fusion`):
frames from the sources, cleaned and expressed in the cell frame G, for the recognizers."""
