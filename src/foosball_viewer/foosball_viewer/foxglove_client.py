"""A minimal Foxglove WebSocket client (protocol v1): what `foosball bench ros --viewer client`
uses to be the one client watching a game. No Foxglove app needed."""

from __future__ import annotations

import asyncio
import json
import threading

SUBPROTOCOLS = ['foxglove.sdk.v1', 'foxglove.websocket.v1']
MESSAGE_DATA = 0x01


class WatchingClient:
    """Connects to ws://127.0.0.1:PORT in a thread, subscribes to `topics`, counts the
    messages it receives until the server goes away or stop() is called."""

    def __init__(self, url: str, topics: tuple[str, ...]) -> None:
        self.url = url
        self.topics = topics
        self.received = 0
        self.error: str | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def start(self) -> WatchingClient:
        self._thread.start()
        return self

    def stop(self, timeout: float = 5.0) -> int:
        self._stop.set()
        self._thread.join(timeout)
        return self.received

    def _run(self) -> None:
        try:
            asyncio.run(self._watch())
        except Exception as error:  # the server ended with the game: counted until then
            if not self._stop.is_set() and self.received == 0:
                self.error = f'{type(error).__name__}: {error}'

    async def _watch(self) -> None:
        import websockets

        async with websockets.connect(self.url, subprotocols=SUBPROTOCOLS,
                                      max_size=None) as ws:
            subscribed: set[int] = set()
            while not self._stop.is_set():
                try:
                    message = await asyncio.wait_for(ws.recv(), 0.2)
                except TimeoutError:
                    continue
                if isinstance(message, bytes):
                    if message[0] == MESSAGE_DATA:
                        self.received += 1
                    continue
                op = json.loads(message)
                if op.get('op') != 'advertise':
                    continue
                wanted = [{'id': channel['id'], 'channelId': channel['id']}
                          for channel in op['channels']
                          if channel['topic'] in self.topics and channel['id'] not in subscribed]
                if wanted:
                    subscribed.update(item['id'] for item in wanted)
                    await ws.send(json.dumps({'op': 'subscribe', 'subscriptions': wanted}))
