"""Physical constants, one place, with unit and source."""

G_M_S2 = 9.81  # gravity [m/s^2], the value docs/model.md's numbers use
