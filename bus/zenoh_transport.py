"""The Zenoh transport: a client session of the run's router, its callbacks posted to the EventLoop."""
from __future__ import annotations

import zenoh

from bus.loop import EventLoop
from bus.transport import AliveCallback, QueryHandler, RepliesCallback, SampleCallback, keyexpr_matches

QUERY_TIMEOUT_S = 2.0


class ZenohTransport:
    """Implements bus.transport.Transport over one zenoh Session (opened from a JSON5 config)."""

    def __init__(self, config_json5: str, loop: EventLoop | None = None):
        self.loop = loop or EventLoop()
        self.session = zenoh.open(zenoh.Config.from_json5(config_json5))
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._keep: list[object] = []
        self._tokens: dict[str, zenoh.LivelinessToken] = {}

    def put(self, key: str, payload: bytes) -> None:
        publisher = self._publishers.get(key)
        if publisher is None:
            publisher = self.session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK,
                                                       express=True)
            self._publishers[key] = publisher
        publisher.put(payload)

    def subscribe(self, keyexpr: str, callback: SampleCallback) -> None:
        post = self.loop.post

        def on_sample(sample: zenoh.Sample) -> None:
            if sample.kind == zenoh.SampleKind.PUT:
                key, payload = str(sample.key_expr), sample.payload.to_bytes()
                post(lambda: callback(key, payload))

        self._keep.append(self.session.declare_subscriber(keyexpr, on_sample))

    def declare_alive(self, key: str) -> None:
        self._tokens[key] = self.session.liveliness().declare_token(key)

    def withdraw_alive(self, key: str) -> None:
        token = self._tokens.pop(key, None)
        if token is not None:
            token.undeclare()

    def watch_alive(self, keyexpr: str, callback: AliveCallback) -> None:
        post = self.loop.post

        def on_sample(sample: zenoh.Sample) -> None:
            key, alive = str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT
            post(lambda: callback(key, alive))

        self._keep.append(self.session.liveliness().declare_subscriber(keyexpr, on_sample, history=True))

    def serve(self, keyexpr: str, handler: QueryHandler) -> None:
        loop = self.loop

        def on_query(query: zenoh.Query) -> None:
            selector = str(query.key_expr)

            def answer() -> None:
                try:
                    for key, payload in handler(selector):
                        if keyexpr_matches(selector, key):
                            query.reply(key, payload)
                finally:
                    query.drop()
            loop.post(answer)

        self._keep.append(self.session.declare_queryable(keyexpr, on_query))

    def query(self, selector: str, callback: RepliesCallback) -> None:
        replies: list[tuple[str, bytes]] = []
        post = self.loop.post

        def on_reply(reply: zenoh.Reply) -> None:
            if reply.ok is not None:
                replies.append((str(reply.ok.key_expr), reply.ok.payload.to_bytes()))

        def on_end() -> None:
            post(lambda: callback(list(replies)))

        self.session.get(selector, zenoh.handlers.Callback(on_reply, on_end), target=zenoh.QueryTarget.ALL,
                         consolidation=zenoh.ConsolidationMode.NONE, timeout=QUERY_TIMEOUT_S)

    def close(self) -> None:
        for entity in self._keep + list(self._tokens.values()):
            undeclare = getattr(entity, "undeclare", None)
            if undeclare is not None:
                try:
                    undeclare()
                except Exception:  # noqa: BLE001 - closing must go on whatever one entity says
                    pass
        self._keep.clear()
        self._tokens.clear()
        self.session.close()
