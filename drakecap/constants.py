"""Physical constants shared by the stages (SI units)."""

GRAVITY = 9.80665               # m/s^2, standard gravity: OpenSim's models' default too
