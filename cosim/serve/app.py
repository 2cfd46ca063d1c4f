"""The workbench's web server: Starlette routes, the page's websocket, the security rules.

Security (``cosim serve``)
--------------------------
* It binds 127.0.0.1 unless told otherwise; any other host needs a token (the CLI refuses
  to start without one). With a token, every request but the page's static files carries
  it (``?token=`` or the ``X-Cosim-Token`` header), compared in constant time.
* Every request's ``Host`` header must be the bound ``host:port`` (``localhost:port`` too
  when bound to the loopback address): a DNS-rebinding page reaches the server under its
  own name and is refused.
* The websocket's ``Origin`` must be this server (cross-site websocket hijacking); an HTTP
  request that sends an ``Origin`` must send this one.
* Diagrams open only from the files given on the command line or under ``--root``: no
  absolute path, no ``..``, and the resolved path (symlinks followed) must stay under the
  root.
* Page values are JSON numbers, strings or lists, checked by the loader's own rules
  (:mod:`cosim.serve.page`); nothing is evaluated. Requests and websocket messages are
  bounded in size, open pages and live runs per page in number.
* A failing run is reported to its page in one line; the server keeps serving.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import hmac
import importlib.util
import json
import secrets
import socket
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import TYPE_CHECKING, Any

from cosim.errors import CosimError
from cosim.serve.refused import RefusedError

if TYPE_CHECKING:
    from cosim.serve.page import PageSession, Update

# cosim.serve.page (numba, the blocks, the loader) is imported by the first page's
# websocket or the warm-up thread, not before the server answers: the page paints first

STATIC = Path(__file__).parent / "static"
STATIC_FILES = {
    "app.js": "text/javascript",
    "diagram.js": "text/javascript",
    "plots.js": "text/javascript",
    "arm3d.js": "text/javascript",
    "style.css": "text/css",
}
#: Bounds: bytes of a request body or websocket message, open pages, update budget [s].
MAX_MESSAGE, MAX_PAGES, BUDGET_S = 64 * 1024, 8, 0.05
#: The streaming period of the traces and the delay of a run's first traces [s] (progress
#: goes after every step: 20 a second). A streamed frame waits until the page has drawn
#: the one before (its "drawn" message, or FRAME_ACK_S without one): a slow draw is never
#: queued behind, and a short run (a slider move) is drawn once, when it ends.
FRAME_S, FIRST_FRAME_S, FRAME_ACK_S = 0.09, 0.3, 2.0
#: Traces stream only while the run has at least this much wall time left [s]: a run about
#: to end (a slider move's) is drawn once, at its end, not held up by a draw of its middle.
STREAM_LEFT_S = 0.5
LOOPBACK = ("127.0.0.1", "localhost", "::1")


class ServeError(CosimError):
    """A refused start of ``cosim serve`` (one line, exit 2)."""


@dataclass
class ServeConfig:
    """What the server serves and how it is guarded."""

    host: str = "127.0.0.1"
    port: int = 8765
    token: str | None = None
    diagrams: list[Path] = field(default_factory=list)  # files given on the command line
    root: Path | None = None
    engine: str = "compiled"

    def __post_init__(self) -> None:
        if self.host not in LOOPBACK and not self.token:
            raise ServeError(
                f"--host {self.host}: a server reachable from other machines needs --token "
                "(e.g. --token with no value for a random one)"
            )

    @property
    def hosts(self) -> set[str]:
        """The Host headers accepted."""
        names = {self.host}
        if self.host in LOOPBACK:
            names |= {"127.0.0.1", "localhost"}
        return {f"{h}:{self.port}" for h in names} | (
            {f"[::1]:{self.port}"} if self.host == "::1" else set()
        )

    @property
    def url(self) -> str:
        """The page's address (with the token, as Jupyter prints it)."""
        base = f"http://{self.host}:{self.port}/"
        return base + (f"?token={self.token}" if self.token else "")


def plotly_js() -> Path:
    """The plotly.min.js bundled in the installed ``plotly`` package (no CDN)."""
    spec = importlib.util.find_spec("plotly")
    if spec is None or not spec.submodule_search_locations:
        raise ServeError("the web extra is not installed: pip install 'armcosim[web]'")
    path = Path(next(iter(spec.submodule_search_locations))) / "package_data" / "plotly.min.js"
    if not path.is_file():
        raise ServeError(f"plotly.min.js not found in the plotly package ({path})")
    return path


class PlotlyBundle:
    """plotly.min.js under a name of its content (``/plotly-<digest>.min.js``: cached by
    the browser as immutable), gzipped once in the background after its first request
    (4.8 MB, 1.4 MB gzipped: nothing spent at start-up, when a warm browser asks for
    nothing) and from then on served gzipped to the browsers that take it."""

    def __init__(self, path: Path):
        self.path = path
        stat = path.stat()
        import hashlib

        key = f"{path}:{stat.st_size}:{stat.st_mtime_ns}".encode()
        self.digest = hashlib.sha256(key).hexdigest()[:12]
        self.url = f"/plotly-{self.digest}.min.js"
        self._gzip: bytes | None = None
        self._started = False
        self._lock = threading.Lock()

    def compress(self) -> None:
        """Make the gzipped copy (once)."""
        import gzip

        data = gzip.compress(self.path.read_bytes(), compresslevel=6, mtime=0)
        with self._lock:
            self._gzip = data

    def gzipped(self) -> bytes | None:
        """The gzipped copy when it is ready, else None (the plain file is served) and
        its making started on a thread."""
        with self._lock:
            if self._gzip is None and not self._started:
                self._started = True
                threading.Thread(target=self.compress, daemon=True).start()
            return self._gzip


class Catalogue:
    """The diagrams the server may open (module docstring, security)."""

    def __init__(self, diagrams: list[Path], root: Path | None):
        self.given = {}
        for p in diagrams:
            p = Path(p)
            if not p.is_file():
                raise ServeError(f"{p}: no such diagram file")
            self.given[p.name] = p.resolve()
        self.root = None if root is None else Path(root).resolve()
        if self.root is not None and not self.root.is_dir():
            raise ServeError(f"--root {root}: not a directory")

    def names(self) -> list[str]:
        out = list(self.given)
        if self.root is not None:
            for p in sorted(self.root.rglob("*.toml")):
                try:
                    rel = p.resolve().relative_to(self.root)
                except ValueError:  # a symlink out of the root
                    continue
                name = rel.as_posix()
                if name not in out:
                    out.append(name)
        return out

    def resolve(self, name: str) -> Path:
        """The file of ``name``; raises RefusedError for anything outside the rules."""
        if not isinstance(name, str) or not name or len(name) > 300 or "\x00" in name:
            raise RefusedError("diagram", "bad diagram name")
        if name in self.given:
            return self.given[name]
        pure = PurePosixPath(name)
        if self.root is None or pure.is_absolute() or "\\" in name or ".." in pure.parts:
            raise RefusedError("diagram", f"{name!r} is not one of the diagrams served")
        path = (self.root / pure).resolve()
        try:
            path.relative_to(self.root)
        except ValueError:
            raise RefusedError("diagram", f"{name!r} leaves the root") from None
        if path.suffix != ".toml" or not path.is_file():
            raise RefusedError("diagram", f"{name!r} is not a diagram file under the root")
        return path


def create_app(config: ServeConfig) -> Any:
    """The Starlette application of ``config``."""
    from starlette.applications import Starlette
    from starlette.concurrency import run_in_threadpool
    from starlette.requests import Request
    from starlette.responses import FileResponse, JSONResponse, PlainTextResponse, Response
    from starlette.routing import Route, WebSocketRoute
    from starlette.websockets import WebSocket, WebSocketDisconnect

    catalogue = Catalogue(config.diagrams, config.root)
    pages: dict[str, PageSession] = {}
    bundle = PlotlyBundle(plotly_js())
    index_html = (
        (STATIC / "index.html").read_text(encoding="utf-8").replace("/plotly.min.js", bundle.url)
    )
    origins = {f"http://{h}" for h in config.hosts}
    csp = (
        "default-src 'self'; script-src 'self'; style-src 'self' 'unsafe-inline'; "
        "img-src 'self' data: blob:; font-src 'self' data:; "
        f"connect-src 'self' {' '.join('ws://' + h for h in sorted(config.hosts))}; "
        "frame-ancestors 'none'; base-uri 'none'; form-action 'none'"
    )

    def token_ok(params: Any, headers: Any) -> bool:
        if not config.token:
            return True
        given = params.get("token") or headers.get("x-cosim-token") or ""
        return hmac.compare_digest(given.encode(), config.token.encode())

    class Guard:
        """Host, Origin, token and size checks on every request (module docstring)."""

        def __init__(self, app: Any):
            self.app = app

        async def __call__(self, scope: Any, receive: Any, send: Any) -> None:
            if scope["type"] not in ("http", "websocket"):
                await self.app(scope, receive, send)
                return
            headers = {k.decode("latin-1"): v.decode("latin-1") for k, v in scope["headers"]}
            why = None
            if headers.get("host") not in config.hosts:
                why = "wrong Host header (this server answers only to its own address)"
            elif scope["type"] == "websocket" and headers.get("origin") not in origins:
                why = "wrong websocket Origin"
            elif "origin" in headers and headers["origin"] not in origins:
                why = "cross-origin request"
            elif int(headers.get("content-length") or 0) > MAX_MESSAGE:
                why = "request too large"
            else:
                from urllib.parse import parse_qs

                qs = {k: v[0] for k, v in parse_qs(scope.get("query_string", b"").decode()).items()}
                public = scope["path"].startswith("/static/") or scope["path"] in (
                    "/plotly.min.js",
                    bundle.url,
                )
                if not public and not token_ok(qs, headers):
                    why = "missing or wrong token"
            if why is None:
                await self.app(scope, receive, send)
                return
            if scope["type"] == "websocket":
                await send({"type": "websocket.close", "code": 1008, "reason": why})
                return
            status = 413 if why == "request too large" else 403
            await PlainTextResponse(why, status_code=status)(scope, receive, send)

    def secured(resp: Response, *, cache: str | None = None) -> Response:
        resp.headers["Content-Security-Policy"] = csp
        resp.headers["X-Content-Type-Options"] = "nosniff"
        resp.headers["Referrer-Policy"] = "no-referrer"
        # the page's code may be cached (plotly.min.js for good: its name is its
        # content's); data never
        resp.headers["Cache-Control"] = cache or "no-store"
        return resp

    async def index(request: Request) -> Response:
        return secured(Response(index_html, media_type="text/html"))

    async def static(request: Request) -> Response:
        name = request.path_params["name"]
        if name not in STATIC_FILES:
            return PlainTextResponse("not found", status_code=404)
        return secured(FileResponse(STATIC / name, media_type=STATIC_FILES[name]),
                       cache="private, no-cache")  # fmt: skip

    async def plotly(request: Request) -> Response:
        immutable = request.url.path == bundle.url
        cache = "public, max-age=31536000, immutable" if immutable else "private, max-age=600"
        packed = bundle.gzipped()
        if packed is not None and "gzip" in request.headers.get("accept-encoding", ""):
            headers = {"Content-Encoding": "gzip", "Vary": "Accept-Encoding"}
            resp = Response(packed, media_type="text/javascript", headers=headers)
            return secured(resp, cache=cache)
        return secured(FileResponse(bundle.path, media_type="text/javascript"), cache=cache)

    async def favicon(request: Request) -> Response:
        return Response(status_code=204)

    async def diagrams(request: Request) -> Response:
        return secured(JSONResponse({"diagrams": catalogue.names()}))

    def page_of(request: Request) -> PageSession:
        page = pages.get(request.path_params["sid"])
        if page is None:
            raise RefusedError("session", "no such page session")
        return page

    async def download(request: Request) -> Response:
        try:
            data, name = await run_in_threadpool(
                page_of(request).download, request.query_params.get("format", "npz")
            )
        except RefusedError as exc:
            return JSONResponse({"key": exc.key, "message": str(exc)}, status_code=400)
        headers = {"Content-Disposition": f'attachment; filename="{name}"'}
        return secured(Response(data, media_type="application/octet-stream", headers=headers))

    async def figure(request: Request) -> Response:
        fmt = request.query_params.get("format", "png")
        try:
            data, name = await run_in_threadpool(
                page_of(request).figure, request.query_params.get("name", ""), fmt
            )
        except RefusedError as exc:
            return JSONResponse({"key": exc.key, "message": str(exc)}, status_code=400)
        media = "image/png" if fmt == "png" else "image/svg+xml"
        headers = {"Content-Disposition": f'attachment; filename="{name}"'}
        return secured(Response(data, media_type=media, headers=headers))

    async def websocket(ws: WebSocket) -> None:
        await ws.accept()
        name = ws.query_params.get("diagram", "")
        if len(pages) >= MAX_PAGES:
            await ws.send_json({"type": "fatal", "message": f"at most {MAX_PAGES} open pages"})
            await ws.close(1013)
            return
        try:
            path = catalogue.resolve(name)
            columns = ws.query_params.get("columns")
            page = await run_in_threadpool(open_page, path, config.engine)
            if columns is not None and columns.isdigit():
                page.view(None, int(columns))
        except (RefusedError, CosimError, OSError) as exc:
            await ws.send_json({"type": "fatal", "message": str(exc)})
            await ws.close(1008)
            return
        sid = secrets.token_urlsafe(12)
        pages[sid] = page
        send_lock = asyncio.Lock()
        wake = asyncio.Event()
        #: when the page was sent a streamed frame it has not said it drew (0: none)
        unacked = [0.0]
        #: the arm's frames being computed for the page (one at a time)
        arm_task: list[asyncio.Task[None] | None] = [None]

        async def send(msg: Any) -> None:
            async with send_lock:
                if isinstance(msg, bytes):
                    await ws.send_bytes(msg)
                else:
                    await ws.send_text(json.dumps(msg, allow_nan=False))

        async def push(update: Update) -> None:
            await send({"type": "progress", "gen": update.gen, **update.info})
            if update.frame is not None:
                await send(update.frame)
            if update.metrics is not None:
                await send({"type": "metrics", "gen": update.gen, **update.metrics})
            # the arm in 3-D (fk of the recorded q) is sent when the page asks ("arm"):
            # when it shows the view, after it has drawn the run's traces
            if update.final and update.info.get("error"):
                await send({"type": "run_error", "gen": update.gen,
                            "message": update.info["error"]})  # fmt: skip

        async def drive() -> None:
            last, started, run_gen = 0.0, 0.0, -1
            while True:
                await wake.wait()
                wake.clear()
                while page.playing:
                    gen = page.gen
                    now = time.monotonic()
                    if gen != run_gen:
                        run_gen, started = gen, now
                    # traces at most every FRAME_S, none before FIRST_FRAME_S, none while
                    # the page draws the last (module constants)
                    due = (now - last >= FRAME_S and now - started >= FIRST_FRAME_S
                           and (not unacked[0] or now - unacked[0] > FRAME_ACK_S)
                           and page.time_left() >= STREAM_LEFT_S)  # fmt: skip
                    update = await run_in_threadpool(
                        functools.partial(page.advance, gen, BUDGET_S, frame=due)
                    )
                    if update is None or update.gen != page.gen:
                        continue  # computed for a stale value: dropped (latest wins)
                    if update.frame is not None:
                        last = time.monotonic()
                        unacked[0] = last
                    await push(update)

        async def new_generation(gen: int) -> None:
            # the previous run's traces: the page keeps the last complete run it drew
            await send({"type": "accepted", "gen": gen})
            wake.set()

        async def send_arm() -> None:
            try:
                frame = await run_in_threadpool(page.arm_frames)
                if frame is not None:
                    await send(frame)
            except CosimError as exc:
                with contextlib.suppress(WebSocketDisconnect, RuntimeError):
                    await send({"type": "invalid", "op": "arm", "key": "", "message": str(exc)})
            except (WebSocketDisconnect, RuntimeError):  # the page went away meanwhile
                pass

        async def handle(msg: dict[str, Any]) -> None:
            op, req = msg.get("op"), msg.get("req")
            try:
                if op == "edit":
                    changes = msg.get("changes")
                    if not isinstance(changes, dict) or not 1 <= len(changes) <= 16:
                        raise RefusedError("changes", "expected {'block.param': value}")
                    await new_generation(await run_in_threadpool(page.edit, changes))
                elif op == "run":
                    again = await run_in_threadpool(page.play)
                    if not again:
                        await new_generation(await run_in_threadpool(page.restart))
                    wake.set()
                elif op == "reset":
                    gen = await run_in_threadpool(lambda: page.restart(play=False))
                    await new_generation(gen)
                    await push(await run_in_threadpool(page.update))
                elif op == "pause":
                    page.pause()
                    await send({"type": "paused", "req": req})
                elif op == "step":
                    await run_in_threadpool(page.step, msg.get("ticks"))
                    wake.set()
                elif op == "checkpoint":
                    cp = await run_in_threadpool(page.checkpoint)
                    await send({"type": "checkpoint", "req": req, **cp})
                elif op == "rollback":
                    await run_in_threadpool(page.rollback, msg.get("id"))
                    await push(await run_in_threadpool(page.update))
                    await send({"type": "rolled_back", "req": req, "id": msg.get("id")})
                elif op == "fork":
                    changes = msg.get("changes") or {}
                    if not isinstance(changes, dict) or len(changes) > 16:
                        raise RefusedError("changes", "expected {'block.param': value}")
                    gen = await run_in_threadpool(page.fork, msg.get("id"), changes)
                    await send({"type": "accepted", "gen": gen, "fork": True})
                    wake.set()
                elif op == "pin":
                    await run_in_threadpool(page.pin)
                    for frame in page.pinned_frames():
                        await send(frame)
                elif op == "tune":
                    out = await run_in_threadpool(
                        page.tune, msg.get("block"), _int(msg.get("joint", 0)),
                        msg.get("crossover"), msg.get("phase_margin"), msg.get("form", "pid"),
                        msg.get("q"),
                    )  # fmt: skip
                    await send({"type": "tuned", "req": req, **out})
                elif op == "apply":
                    await new_generation(
                        await run_in_threadpool(page.apply_tuned, msg.get("block"))
                    )
                elif op == "save":
                    text = await run_in_threadpool(page.save_gains, msg.get("block"))
                    await send({"type": "saved", "req": req, "message": text})
                elif op == "arm":  # computed aside: the page's next edit is not held up
                    if arm_task[0] is None or arm_task[0].done():
                        arm_task[0] = asyncio.create_task(send_arm())
                elif op == "drawn":  # the page drew the traces it was sent
                    unacked[0] = 0.0
                elif op == "view":  # lazy plot groups opened or closed, the plots' width
                    await run_in_threadpool(page.view, msg.get("open"), msg.get("columns"))
                    if page.live is not None and page.live.k > 0 and not page.playing:
                        await push(await run_in_threadpool(page.update))
                else:
                    raise RefusedError("op", f"unknown operation {op!r}")
            except RefusedError as exc:
                await send({"type": "invalid", "req": req, "op": op, "key": exc.key,
                            "message": str(exc)})  # fmt: skip
            except CosimError as exc:
                await send({"type": "invalid", "req": req, "op": op, "key": "",
                            "message": str(exc)})  # fmt: skip

        driver = asyncio.create_task(drive())
        try:
            await send({"type": "hello", "session": sid, "diagram": page.describe()})
            await new_generation(await run_in_threadpool(page.restart))
            while True:
                raw = await ws.receive()
                if raw["type"] == "websocket.disconnect":
                    break
                text = raw.get("text")
                if text is None or len(text) > MAX_MESSAGE:
                    await send({"type": "invalid", "key": "", "message": "message refused"})
                    continue
                try:
                    msg = json.loads(text)
                except ValueError:
                    msg = None
                if not isinstance(msg, dict):
                    await send({"type": "invalid", "key": "", "message": "not a JSON object"})
                    continue
                await handle(msg)
        except (WebSocketDisconnect, RuntimeError):
            pass
        finally:
            for task in (driver, arm_task[0]):
                if task is not None:
                    task.cancel()
                    with contextlib.suppress(asyncio.CancelledError, Exception):
                        await task
            pages.pop(sid, None)
            await run_in_threadpool(page.close)

    routes = [
        Route("/", index),
        Route("/static/{name}", static),
        Route("/plotly.min.js", plotly),
        Route(bundle.url, plotly),
        Route("/favicon.ico", favicon),
        Route("/api/diagrams", diagrams),
        Route("/api/s/{sid}/download", download),
        Route("/api/s/{sid}/figure", figure),
        WebSocketRoute("/ws", websocket),
    ]
    app = Starlette(routes=routes)
    app.state.pages = pages
    return Guard(app)


def open_page(path: Path, engine: str) -> PageSession:
    """A new page session of the diagram file ``path`` (imports the simulation's modules
    the first time)."""
    from cosim.serve.page import PageSession

    return PageSession(path, engine=engine)


def warm_up(config: ServeConfig) -> None:
    """Import the simulation's modules (numba, the blocks, the loader: about a second)
    while the browser loads the page. Nothing is run: the page's own first run loads its
    diagram's kernels and loop from numba's caches, after its diagram is drawn (a warm-up
    run of another diagram than the page's would only compete with it for the CPU)."""
    with contextlib.suppress(Exception):
        import cosim.core.compiled
        import cosim.serve.page  # noqa: F401


def _int(x: Any) -> int:
    if isinstance(x, bool) or not isinstance(x, int):
        raise RefusedError("joint", f"must be an integer, got {x!r}")
    return x


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port free on ``host`` now (for tests and benchmarks)."""
    with socket.socket() as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


class Server:
    """A uvicorn server on a thread (tests, benchmarks); ``stop()`` ends it."""

    def __init__(self, config: ServeConfig):
        import uvicorn

        self.config = config
        self._server = uvicorn.Server(
            uvicorn.Config(create_app(config), host=config.host, port=config.port,
                           log_level="warning", ws_max_size=MAX_MESSAGE, lifespan="off")
        )  # fmt: skip
        self._thread = threading.Thread(target=self._server.run, daemon=True)

    def start(self) -> Server:
        import time

        self._thread.start()
        deadline = time.monotonic() + 20
        while not self._server.started:
            if time.monotonic() > deadline or not self._thread.is_alive():
                raise ServeError("the server did not start")
            time.sleep(0.02)
        return self

    def stop(self) -> None:
        self._server.should_exit = True
        self._thread.join(timeout=10)
