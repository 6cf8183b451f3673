"""Controllers of the board: the paper's ODE target-inclination controller and the weight shift."""
