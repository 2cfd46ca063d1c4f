"""``cosim serve``: the live tuning workbench in the browser (the optional extra ``web``).

Modules
-------
session
    :class:`~cosim.serve.session.LiveRun`, the one adapter to the core ``Run`` (stepping
    in chunks of bounded wall time, checkpoints, rollback, fork).
page
    :class:`~cosim.serve.page.PageSession`: one page's own diagram, its validated edits,
    the live run (latest wins), traces, tuning, downloads.
layout
    The block diagram's geometry for the page's SVG (the layout of ``cosim diagram``).
traces
    Min/max decimation per pixel column and the binary float32 frames.
tuning
    The tuning panel's design: plant, ``cosim.servo.tune``, margins, Bode, steps.
app
    The Starlette app, the websocket protocol and the security rules.

Starlette, uvicorn and plotly are imported only by :mod:`cosim.serve.app` when a server
starts; ``import cosim.serve`` loads none of them.
"""
