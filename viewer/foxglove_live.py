"""Foxglove live: the recording's visual layer (:mod:`utsim.foxglove`) served over the Foxglove WebSocket protocol.

The same topics and schemas the recorder writes to the MCAP file, built by the same
:class:`utsim.foxglove.VisualLayer`, logged to channels of a `foxglove-sdk` server: open
Foxglove, "Open connection", ``ws://HOST:PORT``. Channels are made on first use.
"""

from __future__ import annotations

import logging

import foxglove
from foxglove.websocket import WebSocketServer

from utsim.foxglove import VisualLayer
from utsim.messages import StateFrame
from utsim.scenario import Scenario

log = logging.getLogger(__name__)


class FoxgloveLive:
    """A Foxglove WebSocket server fed with the visual layer of the frames given to :meth:`on_frame`."""

    def __init__(self, scenario: Scenario | None, host: str = "127.0.0.1", port: int = 8765,
                 name: str = "utsim") -> None:
        self._context = foxglove.Context()
        self._layer = VisualLayer(scenario)
        self._channels: dict[str, foxglove.Channel] = {}
        self._server: WebSocketServer | None = foxglove.start_server(name=name, host=host, port=port,
                                                                      context=self._context)
        log.info("Foxglove live on ws://%s:%d", host, self.port)

    @property
    def port(self) -> int:
        assert self._server is not None
        return int(self._server.port)

    def set_scenario(self, scenario: Scenario | None) -> None:
        """Start again with this scene (e.g. once the scenario has been fetched)."""
        self._layer = VisualLayer(scenario)

    def on_frame(self, frame: StateFrame) -> int:
        """Log the visual messages this frame makes (sim time as log time); returns how many."""
        messages = self._layer.on_frame(frame.sim_time_ns, frame)
        for msg in messages:
            channel = self._channels.get(msg.topic)
            if channel is None:
                schema = foxglove.Schema(name=msg.type_name, encoding="protobuf", data=msg.schema_data)
                channel = self._channels[msg.topic] = foxglove.Channel(
                    msg.topic, schema=schema, message_encoding="protobuf", context=self._context)
            channel.log(msg.data, log_time=frame.sim_time_ns)
        return len(messages)

    def close(self) -> None:
        if self._server is not None:
            self._server.stop()
            self._server = None
        for channel in self._channels.values():
            channel.close()
        self._channels.clear()
