"""``cosim serve``: the live tuning workbench in the browser (needs the ``web`` extra).

Starlette and uvicorn are imported only when this command runs.
"""

from __future__ import annotations

import argparse
import contextlib
import secrets
import sys
import threading
from pathlib import Path

from cosim.cli._args import positive_int

_EPILOG = """examples:
  cosim serve models/diagrams/servo_step.toml
  cosim serve --root models/diagrams --open
  cosim serve --root models/diagrams --host 0.0.0.0 --token      (prints a random token)

It binds 127.0.0.1 unless --host says otherwise; any other host needs --token. The page
opens the diagrams given and those under --root (nothing outside it). Ctrl-C stops it.
"""


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "serve",
        help="the live tuning workbench in the browser (edit, re-run, tune, plots)",
        description="Serve the live tuning workbench: the diagram, its parameters, live "
        "re-runs and plots, the PID tuning panel, checkpoints, the arm in 3-D.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("diagrams", nargs="*", type=Path, metavar="DIAGRAM",
                   help="diagram files the page may open")  # fmt: skip
    p.add_argument("--root", type=Path, help="also serve every diagram under this directory")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default: %(default)s)")
    p.add_argument("--port", type=positive_int, default=8765, help="port (default: %(default)s)")
    p.add_argument("--open", action="store_true", help="open the page in a browser")
    p.add_argument("--token", nargs="?", const="", default=None, metavar="T",
                   help="require this token in every request (no value: a random one)")  # fmt: skip
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from cosim.cli import UsageError

    if not args.diagrams and args.root is None:
        raise UsageError("cosim serve: give diagram files or --root DIR")
    token = args.token
    if token == "":
        token = secrets.token_urlsafe(24)
    from cosim.serve.app import ServeConfig, ServeError, create_app, plotly_js, warm_up

    try:
        config = ServeConfig(args.host, args.port, token, list(args.diagrams), args.root)
        app = create_app(config)
        plotly_js()
    except ServeError as exc:
        raise UsageError(f"cosim serve: {exc}") from None
    import uvicorn

    from cosim.serve.app import MAX_MESSAGE

    threading.Thread(target=warm_up, args=(config,), daemon=True).start()
    print(f"cosim serve: {config.url}", flush=True)
    if args.open:
        import webbrowser

        threading.Timer(0.8, webbrowser.open, (config.url,)).start()
    with contextlib.suppress(KeyboardInterrupt):
        uvicorn.run(app, host=args.host, port=args.port, log_level="warning",
                    ws_max_size=MAX_MESSAGE, lifespan="off")  # fmt: skip
    print("cosim serve: stopped", file=sys.stderr)
    return 0
