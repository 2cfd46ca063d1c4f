"""Figures, drawn with matplotlib without global state.

Every plotting function builds a :class:`matplotlib.figure.Figure` on an Agg canvas (no
``pyplot``) and returns it for the caller to save (``fig.savefig(path)``); the ``save_*``
helpers draw and write PNG files in one call. matplotlib is imported inside the
functions, so ``import cosim`` never loads it.

Modules
-------
kinematics
    IK error histograms (log x), IK convergence (error vs iteration, log y), and the arm
    drawn in 3D from ``Arm.frames`` at several typical poses (equal axis scaling).
signals
    Recorded signals of a simulation run, one axes per block (``cosim run``).
"""
