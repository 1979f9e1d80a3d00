"""A misbehaving OpenAI-compatible server on 127.0.0.1, for the fault-injection tests.

``FaultServer`` answers every request (POST or GET, any path) the way its ``mode`` says:

==================  ==========================================================================
``ok``              a valid chat answer (``ok_body``, a dict; set it per test)
``garbage``         200, a text body that is not JSON
``invalid_json``    200, JSON cut off in the middle
``error_json``      200, ``{"error": {...}}`` and no choices
``429_short``       429 with ``Retry-After: 1``
``429_long``        429 with ``Retry-After: 3600``
``500_echo``        500 whose body echoes the request's Authorization header
``close``           reads the request and closes the connection without a byte
``cut``             ``Content-Length: 1000`` and 20 bytes, then closes
``trickle``         the whole answer (status line included) one byte every 0.3 s
``trickle_body``    status and headers at once, then the body one byte every 0.3 s
``hang``            reads the request and never answers (until the server stops)
``redirect``        302 to ``redirect_to`` (a second local server, to see it gets nothing)
``nan``             200, JSON with ``NaN`` / ``Infinity`` where the numbers belong
``huge``            ``Content-Length: 300000000``, zeros streamed lazily (never allocated)
``huge_chunked``    chunked zeros without end, no Content-Length
==================  ==========================================================================

Every loop in a handler is bounded: by the stop event set when the server closes, by a broken
connection, or by a hard cap of :data:`HANDLER_LIMIT_S` seconds.
"""

from __future__ import annotations

import json
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest

MODES = ("ok", "garbage", "invalid_json", "error_json", "429_short", "429_long", "500_echo", "close", "cut",
         "trickle", "trickle_body", "hang", "redirect", "nan", "huge", "huge_chunked")

#: no handler runs longer than this, whatever the client does
HANDLER_LIMIT_S = 30.0
TRICKLE_S = 0.3
HUGE_BYTES = 300_000_000

#: a logprobs answer whose every number is NaN or infinite (JSON's non-standard literals)
NAN_BODY = (b'{"id": "x", "object": "chat.completion", "choices": [{"index": 0, "finish_reason": "stop", '
            b'"message": {"role": "assistant", "content": "{\\"progress\\": NaN}"}, "logprobs": {"content": '
            b'[{"token": "A", "logprob": NaN, "top_logprobs": [{"token": "A", "logprob": NaN}, '
            b'{"token": "B", "logprob": Infinity}, {"token": "C", "logprob": -Infinity}]}]}}]}')


class FaultServer:
    """See the module docstring. ``requests`` records (method, path, headers, body bytes)."""

    def __init__(self, mode: str = "ok"):
        self.mode = mode
        self.ok_body: dict = {"choices": [{"index": 0, "message": {"role": "assistant", "content": "A"},
                                           "finish_reason": "stop"}]}
        self.redirect_to: str | None = None
        self.requests: list[tuple[str, str, dict, bytes]] = []
        self.stopping = threading.Event()
        self._lock = threading.Lock()
        outer = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"

            def log_message(self, *a):  # quiet
                pass

            def do_POST(self):
                self._serve()

            def do_GET(self):
                self._serve()

            def _serve(self):
                n = int(self.headers.get("Content-Length", 0) or 0)
                body = self.rfile.read(n) if n else b""
                with outer._lock:
                    outer.requests.append((self.command, self.path, dict(self.headers), body))
                    mode = outer.mode
                self.close_connection = True
                try:
                    getattr(self, "_" + mode)()
                except (BrokenPipeError, ConnectionResetError, ConnectionAbortedError, TimeoutError, OSError):
                    pass  # the client went away: what these tests want it to be able to do

            # -- helpers ---------------------------------------------------------------------
            def _send(self, status: int, body: bytes, headers: dict | None = None, ctype="application/json"):
                self.send_response(status)
                self.send_header("Content-Type", ctype)
                self.send_header("Content-Length", str(len(body)))
                for k, v in (headers or {}).items():
                    self.send_header(k, v)
                self.send_header("Connection", "close")
                self.end_headers()
                self.wfile.write(body)

            def _until(self) -> float:
                return time.monotonic() + HANDLER_LIMIT_S

            def _drip(self, data: bytes) -> None:
                end = self._until()
                for i in range(len(data)):
                    if outer.stopping.is_set() or time.monotonic() > end:
                        return
                    self.wfile.write(data[i:i + 1])
                    self.wfile.flush()
                    outer.stopping.wait(TRICKLE_S)

            # -- modes -----------------------------------------------------------------------
            def _ok(self):
                self._send(200, json.dumps(outer.ok_body).encode())

            def _garbage(self):
                self._send(200, b"<html><body>Service temporarily unavailable, try again</body></html>",
                           ctype="text/html")

            def _invalid_json(self):
                self._send(200, b'{"choices": [{"message": {"content": "A"')

            def _error_json(self):
                self._send(200, json.dumps({"error": {"message": "the model is overloaded",
                                                      "type": "server_error"}}).encode())

            def _429_short(self):
                self._send(429, b'{"error": "slow down"}', {"Retry-After": "1"})

            def _429_long(self):
                self._send(429, b'{"error": "come back in an hour"}', {"Retry-After": "3600"})

            def _500_echo(self):
                auth = self.headers.get("Authorization", "")
                self._send(500, json.dumps({"error": f"internal error; you sent {auth}"}).encode())

            def _close(self):
                pass  # close_connection: the socket closes with nothing written

            def _cut(self):
                self.send_response(200)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", "1000")
                self.end_headers()
                self.wfile.write(b'{"choices": [{"message"')
                self.wfile.flush()

            def _response_bytes(self) -> bytes:
                body = json.dumps(outer.ok_body).encode()
                return (b"HTTP/1.1 200 OK\r\nContent-Type: application/json\r\nContent-Length: "
                        + str(len(body)).encode() + b"\r\nConnection: close\r\n\r\n" + body)

            def _trickle(self):
                self._drip(self._response_bytes())

            def _trickle_body(self):
                raw = self._response_bytes()
                head, body = raw.split(b"\r\n\r\n", 1)
                self.wfile.write(head + b"\r\n\r\n")
                self.wfile.flush()
                self._drip(body)

            def _hang(self):
                outer.stopping.wait(HANDLER_LIMIT_S)

            def _redirect(self):
                self._send(302, b"", {"Location": outer.redirect_to or "http://127.0.0.1:9/v1/chat/completions"})

            def _nan(self):
                self._send(200, NAN_BODY)

            def _huge(self):
                self.send_response(200)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(HUGE_BYTES))
                self.end_headers()
                self._zeros(HUGE_BYTES, chunked=False)

            def _huge_chunked(self):
                self.send_response(200)
                self.send_header("Content-Type", "application/json")
                self.send_header("Transfer-Encoding", "chunked")
                self.end_headers()
                self._zeros(HUGE_BYTES, chunked=True)

            def _zeros(self, total: int, chunked: bool) -> None:
                block = b"0" * 65536
                frame = b"%x\r\n" % len(block) + block + b"\r\n" if chunked else block
                sent, end = 0, self._until()
                while sent < total and not outer.stopping.is_set() and time.monotonic() < end:
                    self.wfile.write(frame)  # raises once the client has closed
                    sent += len(block)

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.server.daemon_threads = True
        self.port = self.server.server_address[1]
        self.url = f"http://127.0.0.1:{self.port}/v1"
        self.thread = threading.Thread(target=self.server.serve_forever, kwargs={"poll_interval": 0.05},
                                       daemon=True)
        self.thread.start()

    @property
    def hits(self) -> int:
        with self._lock:
            return len(self.requests)

    def close(self) -> None:
        self.stopping.set()
        self.server.shutdown()
        self.server.server_close()


# -- fixtures (import them into a test module) ------------------------------------------------

@pytest.fixture
def fault_server():
    srv = FaultServer()
    yield srv
    srv.close()


@pytest.fixture
def redirect_target():
    """A second local server, the target of a redirect: it must receive nothing."""
    srv = FaultServer("ok")
    yield srv
    srv.close()
