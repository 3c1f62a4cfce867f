"""The transport interface (put, subscribe, liveliness, query) and the in-process hub that implements it.

Callbacks are never run on the caller's stack: each transport posts them to its EventLoop, so the
runtime code above is the same for the in-process hub and for Zenoh.
"""
from __future__ import annotations

from typing import Callable, Protocol

from bus.loop import EventLoop

SampleCallback = Callable[[str, bytes], None]          # (key expression, payload)
AliveCallback = Callable[[str, bool], None]            # (key expression, alive?)
QueryHandler = Callable[[str], list[tuple[str, bytes]]]  # selector -> replies (key, payload)
RepliesCallback = Callable[[list[tuple[str, bytes]]], None]


class Transport(Protocol):
    """What a participant, the conductor or the recorder needs from the bus."""

    loop: EventLoop

    def put(self, key: str, payload: bytes) -> None: ...
    def subscribe(self, keyexpr: str, callback: SampleCallback) -> None: ...
    def declare_alive(self, key: str) -> None: ...
    def withdraw_alive(self, key: str) -> None: ...
    def watch_alive(self, keyexpr: str, callback: AliveCallback) -> None: ...
    def serve(self, keyexpr: str, handler: QueryHandler) -> None: ...
    def query(self, selector: str, callback: RepliesCallback) -> None: ...
    def close(self) -> None: ...


def keyexpr_matches(pattern: str, key: str) -> bool:
    """Zenoh-style match of a concrete key against a pattern with `*` (one chunk) and `**` (any)."""
    p_parts, k_parts = pattern.split("/"), key.split("/")

    def match(i: int, j: int) -> bool:
        if i == len(p_parts):
            return j == len(k_parts)
        if p_parts[i] == "**":
            return any(match(i + 1, jj) for jj in range(j, len(k_parts) + 1))
        if j == len(k_parts):
            return False
        return (p_parts[i] == "*" or p_parts[i] == k_parts[j]) and match(i + 1, j + 1)

    return match(0, 0)


class InprocHub:
    """An in-memory bus shared by every component of one process; no sockets, deterministic order."""

    def __init__(self) -> None:
        self.loop = EventLoop()
        self._subs: list[tuple[str, SampleCallback]] = []
        self._alive: dict[str, int] = {}
        self._alive_watchers: list[tuple[str, AliveCallback]] = []
        self._servers: list[tuple[str, QueryHandler]] = []
        self._routes: dict[str, list[SampleCallback]] = {}  # key -> its subscribers, until one is added

    def transport(self) -> "InprocTransport":
        return InprocTransport(self)

    def _subscribe(self, keyexpr: str, callback: SampleCallback) -> None:
        self._subs.append((keyexpr, callback))
        self._routes.clear()

    def _deliver(self, key: str, payload: bytes) -> None:
        route = self._routes.get(key)
        if route is None:
            route = self._routes[key] = [cb for pattern, cb in self._subs if keyexpr_matches(pattern, key)]
        for callback in route:
            self.loop.post(lambda cb=callback: cb(key, payload))

    def _set_alive(self, key: str, alive: bool) -> None:
        count = self._alive.get(key, 0) + (1 if alive else -1)
        self._alive[key] = count
        if (alive and count == 1) or (not alive and count == 0):
            for pattern, callback in self._alive_watchers:
                if keyexpr_matches(pattern, key):
                    self.loop.post(lambda cb=callback: cb(key, alive))


class InprocTransport:
    """One component's handle on an InprocHub."""

    def __init__(self, hub: InprocHub) -> None:
        self.hub = hub
        self.loop = hub.loop
        self._tokens: list[str] = []

    def put(self, key: str, payload: bytes) -> None:
        self.hub._deliver(key, payload)

    def subscribe(self, keyexpr: str, callback: SampleCallback) -> None:
        self.hub._subscribe(keyexpr, callback)

    def declare_alive(self, key: str) -> None:
        self._tokens.append(key)
        self.hub._set_alive(key, True)

    def withdraw_alive(self, key: str) -> None:
        if key in self._tokens:
            self._tokens.remove(key)
            self.hub._set_alive(key, False)

    def watch_alive(self, keyexpr: str, callback: AliveCallback) -> None:
        self.hub._alive_watchers.append((keyexpr, callback))
        for key, count in sorted(self.hub._alive.items()):
            if count > 0 and keyexpr_matches(keyexpr, key):
                self.loop.post(lambda k=key: callback(k, True))

    def serve(self, keyexpr: str, handler: QueryHandler) -> None:
        self.hub._servers.append((keyexpr, handler))

    def query(self, selector: str, callback: RepliesCallback) -> None:
        def answer() -> None:
            replies: list[tuple[str, bytes]] = []
            for _pattern, handler in self.hub._servers:
                replies.extend((k, p) for k, p in handler(selector) if keyexpr_matches(selector, k))
            callback(replies)
        self.loop.post(answer)

    def close(self) -> None:
        for key in self._tokens:
            self.hub._set_alive(key, False)
        self._tokens.clear()
