"""Figures, drawn with matplotlib without global state.

Every plotting function builds a :class:`matplotlib.figure.Figure` on an Agg canvas (no
``pyplot``) under one style (:mod:`cosim.figures.style`: joint colours, thesis sizes) and
returns it for the caller to save (:func:`cosim.figures.style.save`); the ``save_*``
helpers draw and write files in one call. matplotlib is imported inside the functions, so
``import cosim`` never loads it.

Modules
-------
style
    Joint colours (the same joint has the same colour in every figure), sizes, the rc
    settings every figure is drawn under, ``save(fig, path, format)``.
registry
    The figure set of ``cosim figures``: name -> maker(context), drawn and timed.
kinematics
    The arm in typical poses (from ``Arm.frames``, equal axis scaling), the workspace,
    IK error histograms, IK convergence and the damping experiment, the
    random-configuration FK -> IK -> FK verification.
trajectories
    Quintic against trapezoidal joint profiles; a Cartesian straight line against the FK
    of its joint path, with pose errors.
optimal_ik
    Every analytic IK solution of one target as arms, with travel and energy costs.
diagram
    A block diagram drawn from its wiring (``cosim diagram``).
animation
    The arm following a run (``cosim animate``).
signals
    Recorded signals of a simulation run, one axes per block (``cosim run``).
tracking
    An arm run's tracking: reference against actual joints, the error, torques against
    their limits, the TCP path in 3D, and ``tracking_summary`` (``cosim run``).
response
    The step response of a co-simulated loop with its metrics marked (``cosim run``).
servo
    A servo design's step response and Bode plot with its margins (``cosim tune``).
sweep
    A sweep's metric against one parameter, over a grid, or as a Monte Carlo histogram
    (``cosim sweep``).
"""
