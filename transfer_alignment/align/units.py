"""Unit factors of the aligner's outputs and thresholds, SI per unit."""
import math

#: radian per degree.
DEG = math.pi / 180.0
#: radian per arcminute.
ARCMIN = DEG / 60.0
#: m/s^2 per milli-g (standard gravity).
MG = 9.80665e-3
#: rad/s per deg/h.
DEG_H = DEG / 3600.0
#: The gravity-direction checks decide only beyond +-half of standard gravity, m/s^2.
HALF_G = 0.5 * 9.80665
