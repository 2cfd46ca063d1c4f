"""cosim.figures."""
