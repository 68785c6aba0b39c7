"""The tabs of the studio: a session per browser tab, bounded in number, and the rule by which a
newer edit supersedes an older one.

A page asks for a session when it loads (:meth:`Sessions.new`: a random token it keeps) and
numbers its edits 1, 2, 3, … (the *generation*). :meth:`Session.work` runs one edit at a time per
session and never queues stale ones:

- an edit whose generation is not newer than one the session has already seen is answered
  ``superseded`` at once;
- an edit that waits for the session's run in progress is answered ``superseded`` as soon as a
  newer edit arrives (at most one edit waits per session: the newest);
- the edit that runs is computed in a worker thread (at most :data:`MAX_PARALLEL_RUNS` runs at
  once over all sessions, so that many tabs cannot make the machine hold many runs at once); if
  a newer edit arrives meanwhile the run is asked to stop (the simulation stops at its next
  progress report, at most 0.5 s later, and the analysis after it is skipped) and its answer is
  dropped (``superseded``), so the page only ever draws its newest edit.

The sessions are bounded (:data:`MAX_SESSIONS`, least recently used first out) and a session
holds no run, no result and no scenario between requests: its memory is a few counters, whatever
the number of edits. A run's own memory is bounded by the caps of scenario files (the
duration's plant steps, the site's vertices, the route's points).
"""

from __future__ import annotations

import secrets
import threading
import time
from collections import OrderedDict

import anyio
import anyio.to_thread

__all__ = ["Sessions", "Session", "Superseded", "MAX_SESSIONS", "MAX_PARALLEL_RUNS"]

#: Most sessions (tabs) kept; the least recently used one is dropped beyond (its page asks for
#: a new one on its next edit).
MAX_SESSIONS = 32
#: Most runs computed at once, over all sessions.
MAX_PARALLEL_RUNS = 2


class Superseded(Exception):
    """The edit was superseded by a newer edit of the same session (its answer is dropped)."""


class Session:
    """One tab: the newest generation seen, and whether a run of it is in progress."""

    def __init__(self, token: str) -> None:
        self.token = token
        self.newest = 0
        self.runs = 0  # edits computed
        self.superseded = 0  # edits answered ``superseded``
        self.last_used = time.monotonic()
        self._busy = False
        self._changed = None  # an anyio.Event, set when a run ends or a newer edit arrives

    def _wake(self) -> None:
        if self._changed is not None:
            self._changed.set()
        self._changed = None

    def claim(self, generation: int) -> None:
        """Record ``generation`` as the newest edit (waking an older one that waits), or raise
        :class:`Superseded` when it is not newer than one already seen."""
        if generation <= self.newest:
            self.superseded += 1
            raise Superseded
        self.newest = generation
        self._wake()

    def _check(self, generation: int) -> None:
        if generation != self.newest:
            self.superseded += 1
            raise Superseded

    async def work(self, generation: int, fn, *args, limiter=None):
        """``fn(*args, cancelled)`` in a worker thread for edit ``generation`` (module
        docstring); ``cancelled()`` says, from the worker, whether a newer edit has arrived (the
        work may then stop early by raising: its answer is dropped anyway).

        Raises
        ------
        Superseded
            When a newer edit of this session arrived before or while it ran.
        """
        self.claim(generation)
        while self._busy:  # one run at a time: wait for it, unless a newer edit comes first
            if self._changed is None:
                self._changed = anyio.Event()
            await self._changed.wait()
            self._check(generation)
        self._busy = True
        try:
            self.runs += 1
            out = await anyio.to_thread.run_sync(
                fn, *args, lambda: generation != self.newest, limiter=limiter)
        except Exception:
            self._check(generation)  # a stale edit's refusal is dropped as its answer would be
            raise
        finally:
            self._busy = False
            self._wake()
        self._check(generation)  # a newer edit arrived while this one ran: drop the answer
        return out


class Sessions:
    """The sessions, by token, at most ``limit`` of them (least recently used dropped)."""

    def __init__(self, limit: int = MAX_SESSIONS, parallel: int = MAX_PARALLEL_RUNS) -> None:
        if not (isinstance(limit, int) and limit >= 1):
            raise ValueError(f"Sessions: limit = {limit!r} is invalid: give an integer >= 1")
        self.limit = limit
        self._parallel = parallel
        self._limiter = None
        self._by_token: OrderedDict[str, Session] = OrderedDict()
        self._guard = threading.Lock()

    @property
    def limiter(self):
        """The bound on runs computed at once (made in the server's event loop on first use)."""
        if self._limiter is None:
            self._limiter = anyio.CapacityLimiter(self._parallel)
        return self._limiter

    def __len__(self) -> int:
        return len(self._by_token)

    def new(self) -> Session:
        """A new session with a fresh random token (the least recently used one dropped when
        there are ``limit`` already)."""
        with self._guard:
            session = Session(secrets.token_urlsafe(18))
            self._by_token[session.token] = session
            while len(self._by_token) > self.limit:
                self._by_token.popitem(last=False)
            return session

    def get(self, token) -> Session | None:
        """The session of ``token`` (now the most recently used), or None."""
        if not isinstance(token, str):
            return None
        with self._guard:
            session = self._by_token.get(token)
            if session is not None:
                self._by_token.move_to_end(token)
                session.last_used = time.monotonic()
            return session
