"""Physical constants, one place, with unit and source."""

G_M_S2 = 9.81  # gravity [m/s^2], the value docs/model.md's numbers use

# Largest wind component the model accepts [m/s]. Table 1's polynomials are fits over the attack
# angles of an aerostat in operating winds and eq 24 is a subcritical cylinder law; far beyond a
# Category 3 hurricane's 50 m/s they are extrapolation, and the RK4 step would need to shrink
# (docs/model.md §10). An assumption, not from the paper.
MAX_WIND_M_S = 50.0
