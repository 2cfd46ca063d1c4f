"""cosim.core."""
