"""Consistency checks of the arm model behind ``cosim verify`` (they draw with matplotlib,
so they sit above :mod:`cosim.robot` and :mod:`cosim.figures`)."""
