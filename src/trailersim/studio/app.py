"""The studio's web application: one page, its assets, and a JSON API (Starlette).

Routes (every ``POST`` takes ``Content-Type: application/json`` — the upload
``application/octet-stream`` —, a type a page of another site cannot send without the browser
asking first, which this server never allows; and every call but ``/api/session`` names its
session's token):

- ``GET /``: the page; ``GET /static/studio.js``, ``/static/studio.css`` and
  ``/static/plotly.min.js`` (the copy inside the ``plotly`` package): nothing is fetched from
  elsewhere, so the studio works offline.
- ``POST /api/session``: a new session (a tab) with the scenario the studio was started on.
- ``POST /api/run``: ``{session, generation, name, scenario}`` → ``{generation, result}``
  (:func:`trailersim.studio.scene.run_scene`), ``{generation, superseded: true}``, or
  ``{generation, error: [lines]}`` (status 422).
- ``POST /api/plan``: ``{session, generation, name, scenario, goal, time_limit}`` → the planned
  scenario (:func:`trailersim.studio.scene.plan_scene`).
- ``POST /api/load?session=…&name=…``: a scenario file's bytes (an upload) → ``{scenario}``,
  read by the reader of scenario files with its limits
  (:func:`trailersim.files.loads_scenario_dict`).
- ``POST /api/save``: ``{session, name, scenario[, overwrite]}`` → the file's TOML text (the
  page downloads it) or, when the studio was started with a save folder, the file written there.

Requests larger than a scenario file may be (:data:`trailersim.files.MAX_INPUT_BYTES`) are not
read beyond that; a refusal is one line per problem, as the command line's.
"""

from __future__ import annotations

import importlib.resources
import json
import re
from pathlib import Path

from starlette.applications import Starlette
from starlette.datastructures import Headers
from starlette.middleware import Middleware
from starlette.requests import Request
from starlette.responses import FileResponse, JSONResponse, Response
from starlette.routing import Route

from trailersim.errors import ScenarioFileError
from trailersim.files import MAX_INPUT_BYTES, loads_json, loads_scenario_dict
from trailersim.studio.scene import MAX_PLAN_SECONDS, plan_scene, run_scene, scenario_of
from trailersim.studio.session import Sessions, Superseded

__all__ = ["create_app", "LOOPBACK_HOSTS", "saved_toml"]

STATIC = Path(__file__).with_name("static")
#: The names a browser on this machine gives a server bound to the loopback interface (the
#: ``Host`` header is checked against them: a page of another site that renames itself to
#: 127.0.0.1 — DNS rebinding — is refused).
LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "::1")
#: The page may load only what this server serves; it evaluates no text (no eval).
_CSP = ("default-src 'self'; script-src 'self'; style-src 'self' 'unsafe-inline'; "
        "img-src 'self' data: blob:; connect-src 'self'; object-src 'none'; base-uri 'none'; "
        "frame-ancestors 'none'; form-action 'none'")
_HEADERS = {"Content-Security-Policy": _CSP, "X-Content-Type-Options": "nosniff",
            "Referrer-Policy": "no-referrer", "Cache-Control": "no-store"}
#: A name under which a scenario is saved: one plain file name ending in .toml.
_SAVE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._ -]{0,99}\.toml")


class _HostCheck:
    """Refuse (400) a request whose ``Host`` header names none of ``hosts`` (``"*"``: any);
    the port and an IPv6 address's brackets are not part of the name."""

    def __init__(self, app, hosts) -> None:
        self.app, self.hosts = app, {h.lower() for h in hosts}

    async def __call__(self, scope, receive, send) -> None:
        if scope["type"] == "http" and "*" not in self.hosts:
            from urllib.parse import urlsplit

            try:
                name = urlsplit("//" + Headers(scope=scope).get("host", "")).hostname
            except ValueError:
                name = None
            if name not in self.hosts:
                response = Response("Invalid host header", status_code=400,
                                    media_type="text/plain")
                await response(scope, receive, send)
                return
        await self.app(scope, receive, send)


def _plotly_js() -> Path:
    return Path(str(importlib.resources.files("plotly") / "package_data" / "plotly.min.js"))


def _error(lines, status: int = 422, **extra) -> JSONResponse:
    lines = [lines] if isinstance(lines, str) else list(lines)
    return JSONResponse({**extra, "error": [" ".join(str(x).split()) for x in lines]},
                        status_code=status, headers=_HEADERS)


def _ok(content: dict) -> JSONResponse:
    return JSONResponse(content, headers=_HEADERS)


def _name(value, default: str = "scenario.toml") -> str:
    """A file name as shown in messages: printable, at most 100 characters."""
    if not isinstance(value, str):
        return default
    text = "".join(c for c in value if c.isprintable()).strip()[:100]
    return text or default


async def _body(request: Request, limit: int = MAX_INPUT_BYTES) -> bytes:
    """The request's body, at most ``limit + 1`` bytes read (the readers refuse more than
    ``limit`` in their own words)."""
    chunks, size = [], 0
    async for chunk in request.stream():
        chunks.append(chunk)
        size += len(chunk)
        if size > limit:
            break
    return b"".join(chunks)[: limit + 1]


def _is(request: Request, kind: str) -> bool:
    return request.headers.get("content-type", "").split(";")[0].strip().lower() == kind


async def _json_request(request: Request):
    """The request's JSON document and its session, or the response that refuses it."""
    if not _is(request, "application/json"):
        return None, None, _error("the request is not JSON (expected Content-Type: "
                                  "application/json)", 415)
    body = await _body(request)
    try:
        doc = loads_json(body, "request")
    except ScenarioFileError as exc:
        return None, None, _error(exc.problems, 413 if len(body) > MAX_INPUT_BYTES else 400)
    if not isinstance(doc, dict):
        return None, None, _error("request: not a JSON object (expected {session, ...})", 400)
    session = request.app.state.sessions.get(doc.get("session"))
    if session is None:
        return doc, None, _error("this tab's session is unknown or expired (reload the page)",
                                 410, expired=True)
    return doc, session, None


def _generation(doc):
    g = doc.get("generation")
    if isinstance(g, bool) or not isinstance(g, int) or not 0 < g < 2**53:
        return None
    return g


def saved_toml(data: dict, source: str) -> str:
    """The TOML text of a page's scenario fields, checked as a file's first (it reads back,
    with :func:`trailersim.load_scenario`, as the scenario the page ran).

    Raises
    ------
    ScenarioFileError
    """
    import tomli_w

    from trailersim._version import __version__

    scenario_of(data, source)
    try:
        text = tomli_w.dumps(data)
    except (TypeError, ValueError) as exc:
        raise ScenarioFileError(f"{source}: cannot be written as TOML ({exc})") from None
    text = f"# {source}: saved by trailersim {__version__} studio\n\n" + text
    if len(text.encode()) > MAX_INPUT_BYTES:
        raise ScenarioFileError(
            f"{source}: the file would be larger than {MAX_INPUT_BYTES // 2**20} MiB, which a "
            "scenario file may not be (expected fewer vertices: simplify the site)")
    return text


async def _page(request: Request) -> Response:
    return FileResponse(STATIC / "studio.html", media_type="text/html", headers=_HEADERS)


_ASSETS = {"studio.js": "text/javascript", "studio.css": "text/css",
           "plotly.min.js": "text/javascript"}


async def _asset(request: Request) -> Response:
    name = request.path_params["name"]
    if name not in _ASSETS:
        return Response("not found", status_code=404, headers=_HEADERS)
    path = _plotly_js() if name == "plotly.min.js" else STATIC / name
    headers = {**_HEADERS, "Cache-Control": "max-age=3600"} if name == "plotly.min.js" \
        else _HEADERS
    return FileResponse(path, media_type=_ASSETS[name], headers=headers)


async def _new_session(request: Request) -> Response:
    if not _is(request, "application/json"):
        return _error("the request is not JSON (expected Content-Type: application/json)", 415)
    state = request.app.state
    session = state.sessions.new()
    import dataclasses

    from trailersim.control.registry import CONTROLLERS
    from trailersim.geometry import VehicleGeometry
    from trailersim.geometry.site import OBSTACLE_KINDS
    from trailersim.model import VEHICLES
    from trailersim.model.params import VehicleParams

    geometry = VehicleGeometry.for_params(VehicleParams.paper())

    return _ok({"session": session.token, "scenario": state.initial, "name": state.name,
                "save_dir": state.save_dir is not None,
                "limits": {"max_input_bytes": MAX_INPUT_BYTES,
                           "max_plan_seconds": MAX_PLAN_SECONDS},
                "controllers": list(CONTROLLERS), "vehicles": list(VEHICLES),
                "obstacle_kinds": list(OBSTACLE_KINDS),
                "geometry": {f.name: float(getattr(geometry, f.name))
                             for f in dataclasses.fields(geometry)}})


async def _work(request: Request, fn) -> Response:
    doc, session, refused = await _json_request(request)
    if refused is not None:
        return refused
    generation = _generation(doc)
    if generation is None:
        return _error("request: generation must be an integer > 0 (the page numbers its "
                      "edits)", 400)
    source = _name(doc.get("name"))
    try:
        out = await session.work(generation, fn, doc, source,
                                 limiter=request.app.state.sessions.limiter)
    except Superseded:
        return _ok({"generation": generation, "superseded": True})
    except ScenarioFileError as exc:
        return _error(exc.problems, generation=generation)
    return _ok({"generation": generation, "result": out})


def _run(doc, source, cancelled):
    return run_scene(doc.get("scenario"), source, cancelled)


def _plan(doc, source, cancelled):
    return plan_scene(doc.get("scenario"), doc.get("goal"), doc.get("time_limit", 5.0), source,
                      cancelled)


async def _run_route(request: Request) -> Response:
    return await _work(request, request.app.state.runner)


async def _plan_route(request: Request) -> Response:
    return await _work(request, request.app.state.planner)


async def _load(request: Request) -> Response:
    if not _is(request, "application/octet-stream"):
        return _error("the upload is not a file's bytes (expected Content-Type: "
                      "application/octet-stream)", 415)
    if request.app.state.sessions.get(request.query_params.get("session")) is None:
        return _error("this tab's session is unknown or expired (reload the page)", 410,
                      expired=True)
    name = _name(request.query_params.get("name"), "upload.toml")
    data = await _body(request)
    import anyio.to_thread

    try:
        scenario = await anyio.to_thread.run_sync(loads_scenario_dict, data, name,
                                                  limiter=request.app.state.sessions.limiter)
    except ScenarioFileError as exc:
        return _error(exc.problems, 413 if len(data) > MAX_INPUT_BYTES else 422)
    return _ok({"scenario": scenario, "name": name})


async def _save(request: Request) -> Response:
    doc, session, refused = await _json_request(request)
    if refused is not None:
        return refused
    state = request.app.state
    name = _name(doc.get("name"))
    try:
        text = saved_toml(doc.get("scenario"), name)
    except ScenarioFileError as exc:
        return _error(exc.problems)
    if state.save_dir is None:
        return _ok({"toml": text, "name": name})
    if not _SAVE_NAME.fullmatch(name):
        return _error(f"save: {name!r} is not a file name the studio writes (expected a plain "
                      "name of letters, digits, '.', '_', '-' or spaces, ending in .toml)")
    path = state.save_dir / name
    if path.is_symlink() or path.exists() and not path.is_file():
        return _error(f"save: {path} is not a regular file; give another name")
    if path.exists() and doc.get("overwrite") is not True:
        return _error(f"save: {path} exists (confirm to replace it, or give another name)", 409,
                      exists=True)
    from trailersim._atomic import atomic_write_text

    try:
        atomic_write_text(path, text)
    except OSError as exc:
        return _error(f"save: {path}: cannot be written ({exc.strerror or exc})", 500)
    return _ok({"saved": str(path), "name": name})


def create_app(initial: dict, name: str = "scenario.toml", *, save_dir=None,
               hosts=LOOPBACK_HOSTS, sessions: Sessions | None = None, runner=None,
               planner=None) -> Starlette:
    """The studio's application.

    Parameters
    ----------
    initial : dict
        The fields of the scenario every new tab starts with (self-contained, as
        :func:`trailersim.files.load_scenario_dict` gives them).
    name : str
        Its file name, shown in the page and its messages.
    save_dir : path, optional
        The folder into which the page's Save writes (the only place the server writes);
        without one, Save is a download of the browser's.
    hosts : sequence of str
        The ``Host`` names served (default: the loopback's; ``("*",)`` for any).
    sessions : Sessions, optional
        The session table (default: :data:`~trailersim.studio.session.MAX_SESSIONS` sessions).
    runner, planner : callable, optional
        ``fn(request_document, source, cancelled)`` computing an edit and a plan (default: the
        page's scenario through :func:`~trailersim.studio.scene.run_scene` and
        :func:`~trailersim.studio.scene.plan_scene`); for tests.
    """
    json.dumps(initial, allow_nan=False)  # what the page is sent must be JSON
    app = Starlette(routes=[
        Route("/", _page), Route("/static/{name}", _asset),
        Route("/api/session", _new_session, methods=["POST"]),
        Route("/api/run", _run_route, methods=["POST"]),
        Route("/api/plan", _plan_route, methods=["POST"]),
        Route("/api/load", _load, methods=["POST"]),
        Route("/api/save", _save, methods=["POST"]),
    ], middleware=[Middleware(_HostCheck, hosts=tuple(hosts))])
    app.state.initial = initial
    app.state.name = name
    app.state.save_dir = None if save_dir is None else Path(save_dir)
    app.state.sessions = sessions if sessions is not None else Sessions()
    app.state.runner = runner if runner is not None else _run
    app.state.planner = planner if planner is not None else _plan
    return app
