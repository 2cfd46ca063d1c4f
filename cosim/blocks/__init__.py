"""cosim.blocks."""
