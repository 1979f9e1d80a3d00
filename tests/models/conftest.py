"""Fixtures for the model tests: a loopback server that speaks the OpenAI chat API (scripted)."""

from __future__ import annotations

import json
import socket
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import numpy as np
import pytest

from uamcts.domain.state import State


class Reply:
    """One scripted answer: status, body (dict -> JSON, bytes/str as is), headers, delay."""

    def __init__(self, body=None, status=200, headers=None, delay=0.0):
        self.body = body if body is not None else {}
        self.status = status
        self.headers = headers or {}
        self.delay = delay


class FakeOpenAI:
    """A ThreadingHTTPServer on 127.0.0.1 answering from a script (or a function of the request).

    ``replies``: a list consumed in order (the last one repeats); or set ``handler`` to a
    function ``(request_json, headers) -> Reply``. ``requests`` records (path, headers, json).
    """

    def __init__(self):
        self.replies: list[Reply] = []
        self.handler = None
        self.requests: list[tuple[str, dict, dict | None]] = []
        self._lock = threading.Lock()
        outer = self

        class H(BaseHTTPRequestHandler):
            def log_message(self, *a):  # quiet
                pass

            def _answer(self, payload):
                with outer._lock:
                    outer.requests.append((self.path, dict(self.headers), payload))
                    if outer.handler is not None:
                        reply = outer.handler(payload, dict(self.headers))
                    elif outer.replies:
                        reply = outer.replies.pop(0) if len(outer.replies) > 1 else outer.replies[0]
                    else:
                        reply = Reply({"error": "no script"}, status=500)
                if reply.delay:
                    time.sleep(reply.delay)
                body = reply.body
                if isinstance(body, (dict, list)):
                    body = json.dumps(body).encode()
                elif isinstance(body, str):
                    body = body.encode()
                try:
                    self.send_response(reply.status)
                    for k, v in reply.headers.items():
                        self.send_header(k, v)
                    self.send_header("Content-Type", "application/json")
                    self.send_header("Content-Length", str(len(body)))
                    self.end_headers()
                    self.wfile.write(body)
                except (BrokenPipeError, ConnectionResetError):
                    pass

            def do_POST(self):
                n = int(self.headers.get("Content-Length", 0))
                raw = self.rfile.read(n)
                try:
                    payload = json.loads(raw)
                except ValueError:
                    payload = None
                self._answer(payload)

            def do_GET(self):
                self._answer(None)

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), H)
        self.server.daemon_threads = True
        self.port = self.server.server_address[1]
        self.url = f"http://127.0.0.1:{self.port}/v1"
        self.thread = threading.Thread(target=self.server.serve_forever, daemon=True)
        self.thread.start()

    def close(self):
        self.server.shutdown()
        self.server.server_close()


def chat_reply(contents, logprobs=None, refusal=None):
    """A chat.completions body with one choice per content string."""
    if isinstance(contents, str):
        contents = [contents]
    choices = []
    for i, c in enumerate(contents):
        msg = {"role": "assistant", "content": c}
        if refusal:
            msg = {"role": "assistant", "content": None, "refusal": refusal}
        ch = {"index": i, "message": msg, "finish_reason": "stop"}
        if logprobs is not None:
            ch["logprobs"] = {"content": logprobs}
        choices.append(ch)
    return {"id": "x", "object": "chat.completion", "choices": choices}


def top_logprobs(pairs):
    """One answer position whose top alternatives are ``pairs`` of (token, probability)."""
    return {
        "token": pairs[0][0],
        "logprob": float(np.log(pairs[0][1])),
        "top_logprobs": [{"token": t, "logprob": float(np.log(p))} for t, p in pairs],
    }


FakeOpenAI.Reply = Reply
FakeOpenAI.chat_reply = staticmethod(chat_reply)
FakeOpenAI.top_logprobs = staticmethod(top_logprobs)


@pytest.fixture
def fake_openai():
    srv = FakeOpenAI()
    yield srv
    srv.close()


@pytest.fixture
def dead_url():
    """A loopback URL where nothing listens."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    return f"http://127.0.0.1:{port}/v1"


@pytest.fixture
def state():
    return State.from_facts(["at(sink)", "in(mug,cabinet)", "on(apple,dining_table)"])


class SimpleTask:
    def __init__(self, instruction="put the mug in the microwave", progress=None, relevant=None):
        self.instruction = instruction
        self._progress = progress or (lambda s: 0.5)
        if relevant is not None:
            self.relevant_objects = relevant

    def checklist_progress(self, state):
        return self._progress(state)


@pytest.fixture
def task():
    return SimpleTask()


@pytest.fixture
def make_task():
    return SimpleTask
