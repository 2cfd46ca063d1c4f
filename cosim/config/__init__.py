"""cosim.config."""
