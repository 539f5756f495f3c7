"""`bench stack`'s load generator reads each answer's head: a `Connection: close` (nginx's after 1,000 keep-alive
requests) must retire the connection, or its next request fails (16 "lost" requests of two runs were this)."""

from __future__ import annotations

from neckhead.bench.stack import _response_head


def test_an_answer_that_closes_its_connection_is_seen() -> None:
    head = b"HTTP/1.1 200 OK\r\nContent-Type: application/json\r\nContent-Length: 42\r\nConnection: close\r\n\r\n"
    assert _response_head(head) == (200, 42, True)


def test_a_keep_alive_answer_keeps_its_connection() -> None:
    head = b"HTTP/1.1 502 Bad Gateway\r\nContent-Length: 157\r\nConnection: keep-alive\r\n\r\n"
    assert _response_head(head) == (502, 157, False)
