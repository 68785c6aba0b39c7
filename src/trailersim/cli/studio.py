"""``trailersim studio``: the local web application in which a route or a site is dragged and the
closed loop answers each edit (docs/studio.md).

Registered on the ``trailersim`` group by :mod:`trailersim.cli`. The file, the save folder and
the address are checked before the server starts (one line, exit status 2: a bad file, a folder
that is not one, a port in use); Ctrl-C stops the server (one line, exit status 0).
"""

from __future__ import annotations

import errno
import socket
import sys
import threading
from pathlib import Path

import click

from trailersim.cli.types import SafePath, fail
from trailersim.errors import TrailersimError

__all__ = ["studio", "DEFAULT_PORT"]

#: The port the studio listens on unless told otherwise.
DEFAULT_PORT = 8050


def _initial(path: Path | None) -> tuple[dict, str]:
    """The scenario every tab starts with (the file's, its CSVs and site files read in), and its
    name; without a file the default scenario (the paper's)."""
    import math

    from trailersim.files import load_scenario_dict, scenario_to_dict
    from trailersim.sim import Scenario

    if path is None:
        return scenario_to_dict(Scenario()), "scenario.toml"
    data = load_scenario_dict(path)

    def finite(x):
        if isinstance(x, float) and not math.isfinite(x):
            raise TrailersimError(f"{path}: holds the number {x}, which the page cannot hold "
                                  "(expected finite numbers)")
        for v in (x.values() if isinstance(x, dict) else x if isinstance(x, list) else ()):
            finite(v)

    finite(data)
    return data, path.name


def _save_dir(path: Path | None) -> Path | None:
    import os

    if path is None:
        return None
    if not path.is_dir():
        raise TrailersimError(f"--save-dir {str(path)!r}: not a folder (create it first, or "
                              "leave --save-dir out: Save then downloads the file)")
    if not os.access(path, os.W_OK | os.X_OK):
        raise TrailersimError(f"--save-dir {str(path)!r}: not writable (give a folder you can "
                              "write into)")
    return path.resolve()


def _bind(host: str, port: int) -> socket.socket:
    """The listening socket, bound before the server starts (so a port in use is one line)."""
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE)
    except socket.gaierror as exc:
        raise TrailersimError(f"--host {host!r}: not an address of this machine ({exc.strerror}"
                              "; give e.g. 127.0.0.1)") from None
    family, kind, proto, _, address = infos[0]
    sock = socket.socket(family, kind, proto)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind(address)
        sock.listen(128)
    except OSError as exc:
        sock.close()
        if exc.errno == errno.EADDRINUSE:
            raise TrailersimError(f"--port {port}: the port is in use on {host} (another studio "
                                  "or server?); give another with --port N, or --port 0 for "
                                  "any free one") from None
        raise TrailersimError(f"--host {host!r} --port {port}: cannot listen there "
                              f"({exc.strerror or exc})") from None
    sock.set_inheritable(True)
    return sock


def _loopback(host: str) -> bool:
    import ipaddress

    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


@click.command()
@click.argument("scenario_path", metavar="[FILE.toml]", required=False,
                type=SafePath(path_type=Path, dir_okay=False))
@click.option("--port", type=click.IntRange(0, 65535), default=DEFAULT_PORT, show_default=True,
              help="The port to listen on (0: any free one, printed).")
@click.option("--host", default="127.0.0.1", show_default=True,
              help="The address to listen on; another than this machine's loopback makes the "
                   "studio reachable from other machines (a warning says so).")
@click.option("--no-browser", is_flag=True, help="Do not open the page in a browser.")
@click.option("--save-dir", type=SafePath(path_type=Path, file_okay=False), default=None,
              help="A folder into which the page's Save writes its file (the only place the "
                   "server writes); without it, Save downloads the file in the browser.")
def studio(scenario_path: Path | None, port: int, host: str, no_browser: bool,
           save_dir: Path | None) -> None:
    """Open a scenario in the browser: drag the route or the site, and the run, its swept
    envelope, clearances, conflicts and status follow each edit (docs/studio.md)."""
    try:
        import uvicorn

        from trailersim.studio.app import LOOPBACK_HOSTS, create_app
    except ImportError as exc:
        fail(f"the studio needs Starlette and uvicorn ({exc.name} is not installed): "
             "pip install 'trailersim[studio]'")
    try:
        initial, name = _initial(scenario_path)
        folder = _save_dir(save_dir)
        sock = _bind(host, port)
    except TrailersimError as exc:
        fail(str(exc))
    local = _loopback(host)
    if not local:
        click.echo(f"trailersim: warning: --host {host}: the studio is reachable from other "
                   "machines; anyone who reaches it can run scenarios on this one"
                   + (" and write files into --save-dir" if folder is not None else ""),
                   err=True)
    app = create_app(initial, name, save_dir=folder,
                     hosts=LOOPBACK_HOSTS if local else ("*",))
    bound = sock.getsockname()[1]
    shown = host if ":" not in host else f"[{host}]"
    url = f"http://{'127.0.0.1' if host in ('0.0.0.0', '::') else shown}:{bound}/"
    config = uvicorn.Config(app, log_level="warning", access_log=False, lifespan="off",
                            timeout_graceful_shutdown=5)
    server = uvicorn.Server(config)
    line = (f"trailersim studio: {url} ({name}{f'; saves into {folder}' if folder else ''}); "
            "Ctrl-C stops it")
    threading.Thread(target=_when_started, args=(server, line, None if no_browser else url),
                     daemon=True).start()
    import warnings

    # a Ctrl-C before the server's loop runs its first step leaves its coroutine unawaited
    warnings.filterwarnings("ignore", message="coroutine .* was never awaited",
                            category=RuntimeWarning)
    try:
        server.run(sockets=[sock])
    except KeyboardInterrupt:
        pass
    finally:
        sock.close()
    click.echo("trailersim studio: stopped", err=True)
    sys.exit(0)


def _when_started(server, line: str, url: str | None) -> None:
    """Once the server serves: say where (the line a script waits for), and open the page."""
    import time
    import webbrowser

    for _ in range(1200):
        if server.started:
            click.echo(line)
            if url is not None:
                webbrowser.open(url)
            return
        if server.should_exit:
            return
        time.sleep(0.05)
