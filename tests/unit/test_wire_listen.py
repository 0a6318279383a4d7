"""Listeners by kind: a listener asks for the event types it handles and is called for
those only, in the order listeners were registered; one without kinds gets them all."""

from __future__ import annotations

import socket

from link import wire


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def test_listeners_get_the_kinds_they_asked_for_in_order() -> None:
    link = wire.Wire(f"udpin:127.0.0.1:{_free_port()}", None)
    calls: list[tuple[str, str]] = []
    try:
        link.listen(lambda e: calls.append(("all", type(e).__name__)))
        link.listen(lambda e: calls.append(("acks", type(e).__name__)), (wire.CommandAck,))
        link.listen(lambda e: calls.append(("camera", type(e).__name__)),
                    (wire.CaptureStatus, wire.ImageCaptured))
        ack = wire.CommandAck(component_id=1, command=512, result=wire.Result.ACCEPTED,
                              progress=0, result_param2=0)
        status = wire.CaptureStatus(component_id=100, image_count=3)
        clock = wire.ClockSample(12.5)
        link._dispatch([ack, clock, status])
        assert calls == [("all", "CommandAck"), ("acks", "CommandAck"), ("all", "ClockSample"),
                         ("all", "CaptureStatus"), ("camera", "CaptureStatus")]
        calls.clear()
        link.listen(lambda e: calls.append(("late", type(e).__name__)), (wire.ClockSample,))
        link._dispatch([clock])  # a listener added later is routed too
        assert calls == [("all", "ClockSample"), ("late", "ClockSample")]
    finally:
        link.close()
