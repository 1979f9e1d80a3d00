"""A small, robust JSON-over-HTTP client on the standard library (``http.client``).

* **One deadline per call.** ``timeout`` bounds the WHOLE :meth:`HttpClient.request`: connect,
  sending, the status line, the headers, every read of the body, the retries and the backoff
  sleeps between them. Reads go through a socket wrapper that sets the socket's timeout to the
  time left before each ``recv``, so a server trickling a byte at a time fails at the deadline,
  not ``timeout`` per read. (A DNS lookup is the resolver's and is not bounded here.) Callers
  that ask several requests for one question pass one ``deadline`` to all of them
  (:meth:`ChatClient.samples` does).
* **Retries share that deadline.** Connection errors, answers cut short, HTTP 429 and HTTP 5xx
  are retried up to ``retries`` times with exponential backoff (``backoff * 2**attempt``, capped
  at ``max_backoff``, plus a little jitter); no attempt starts and no sleep runs past the
  deadline (the last error is raised instead). A 429's ``Retry-After`` (seconds or an HTTP date)
  is honoured when it fits both ``max_retry_after`` and the time left; a longer one fails at once
  with kind ``http_429``.
* **Bodies are capped** at ``max_body_bytes`` (16 MiB): a larger ``Content-Length`` fails before
  any of the body is read, a body without one fails as soon as it has sent more (``too_large``).
* **Redirects are never followed** (kind ``redirect``, naming the ``Location``): a redirect
  would carry the key to wherever it points.
* Other 4xx answers and bodies that are not JSON fail at once.
* Every failure is a :class:`HttpError` (a :class:`~uamcts.errors.BackendError`) with a
  ``kind``: ``connection`` (refused, reset, closed without an answer, TLS), ``timeout``,
  ``incomplete`` (fewer bytes than ``Content-Length``), ``protocol`` (not HTTP), ``too_large``,
  ``redirect``, ``http_429``, ``http_5xx``, ``http_4xx``, ``bad_json``. Backends turn it into
  their counted fallback; nothing here hangs or crashes the caller.
* The API key is read from the environment variable *named* in the configuration
  (``api_key_env``) at each request, sent as ``Authorization: Bearer ...``, and never stored
  in an attribute, a repr, an exception message or a log line (server text in messages is
  redacted).
* Loopback addresses bypass any HTTP proxy configured in the environment; other hosts use the
  environment's ``http_proxy`` / ``https_proxy`` (``no_proxy`` honoured; an ``https`` endpoint
  through a CONNECT tunnel).
"""

from __future__ import annotations

import email.utils
import http.client
import io
import json
import logging
import math
import os
import random
import re
import socket
import ssl
import time
import urllib.parse
import urllib.request
from collections.abc import Callable
from typing import Any

from uamcts.errors import BackendError, ConfigError

log = logging.getLogger(__name__)

LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "::1", "[::1]")

#: the default cap on an answer's body
MAX_BODY_BYTES = 16 * 1024 * 1024

#: kinds worth another attempt within the deadline (a timeout has used the deadline up)
RETRIED_KINDS = frozenset({"connection", "incomplete", "http_429", "http_5xx"})

_READ_CHUNK = 64 * 1024
_ENV_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
#: query parameters that carry credentials in some APIs (Google's key, Azure's SAS sig, ...)
_SECRET_QUERY = frozenset({"key", "sig", "signature", "code", "access_key"})


class HttpError(BackendError):
    """A request failed; ``kind`` says how, ``status`` is the HTTP status where there was one,
    ``retry_after`` a 429's ``Retry-After`` in seconds (None when absent)."""

    def __init__(self, kind: str, message: str, status: int | None = None, retry_after: float | None = None):
        self.kind = kind
        self.status = status
        self.retry_after = retry_after
        super().__init__(message)


def is_loopback(url: str) -> bool:
    host = urllib.parse.urlsplit(url).hostname or ""
    return host in LOOPBACK_HOSTS or host.startswith("127.")


def check_env_name(option: str, name: object) -> str:
    """``name`` must be the NAME of an environment variable; a value that is not one (a key put
    there by mistake) is refused without echoing it."""
    if not isinstance(name, str) or not _ENV_NAME.match(name):
        raise ConfigError(f"{option} must be the NAME of an environment variable (letters, digits, _), "
                          "not the key itself; export the key and give its variable's name")
    return name


# -- a socket whose reads share one deadline ---------------------------------------------------


def _time_left(deadline: float) -> float:
    left = deadline - time.monotonic()
    if left <= 0:
        raise TimeoutError("the deadline has passed")
    return left


class _DeadlineReader(io.RawIOBase):
    """The read side of a :class:`_DeadlineSocket`: every ``recv`` waits at most until the
    deadline (the socket's timeout is set to the time left before each one)."""

    def __init__(self, owner: "_DeadlineSocket"):
        self._owner = owner

    def readable(self) -> bool:
        return True

    def readinto(self, b) -> int:
        sock = self._owner.sock
        sock.settimeout(_time_left(self._owner.deadline))
        return sock.recv_into(b)

    def close(self) -> None:
        if not self.closed:
            self._owner._reader_closed()
        super().close()


class _DeadlineSocket:
    """Wraps a connected socket for :mod:`http.client`: sends and reads bounded by ``deadline``.
    Closing defers to the last reader, as a socket's own ``makefile`` does (``http.client``
    closes the connection while the response is still being read)."""

    def __init__(self, sock: socket.socket, deadline: float):
        self.sock = sock
        self.deadline = deadline
        self._readers = 0
        self._closed = False

    def makefile(self, mode: str = "rb", *args: Any, **kw: Any):
        if "w" in mode:  # http.client reads through makefile only
            raise ValueError("a deadline socket makes read files only")
        self._readers += 1
        return io.BufferedReader(_DeadlineReader(self))

    def sendall(self, data, *args: Any) -> None:
        self.sock.settimeout(_time_left(self.deadline))
        self.sock.sendall(data, *args)

    def _reader_closed(self) -> None:
        self._readers -= 1
        if self._closed and self._readers <= 0:
            self.sock.close()

    def close(self) -> None:
        self._closed = True
        if self._readers <= 0:
            self.sock.close()

    def hard_close(self) -> None:
        self._closed = True
        self.sock.close()

    def __getattr__(self, name: str) -> Any:  # setsockopt, fileno, ... of the real socket
        return getattr(self.sock, name)


class _DeadlineMixin:
    _deadline: float
    deadline_sock: _DeadlineSocket | None = None

    def connect(self) -> None:
        self.timeout = _time_left(self._deadline)  # connect (and a TLS handshake) within it
        super().connect()  # type: ignore[misc]
        self.deadline_sock = self.sock = _DeadlineSocket(self.sock, self._deadline)  # type: ignore[has-type]


class _HTTPConnection(_DeadlineMixin, http.client.HTTPConnection):
    def __init__(self, host: str, port: int | None, deadline: float):
        self._deadline = deadline
        super().__init__(host, port)


class _HTTPSConnection(_DeadlineMixin, http.client.HTTPSConnection):
    def __init__(self, host: str, port: int | None, deadline: float, context: ssl.SSLContext):
        self._deadline = deadline
        super().__init__(host, port, context=context)


def _env_proxy(scheme: str, host: str) -> tuple[str, int] | None:
    """The environment's proxy for ``scheme://host`` as (host, port), or None."""
    proxy = urllib.request.getproxies().get(scheme)
    if not proxy or urllib.request.proxy_bypass(host):
        return None
    parts = urllib.parse.urlsplit(proxy if "://" in proxy else "http://" + proxy)
    if not parts.hostname:
        return None
    return parts.hostname, parts.port or (443 if parts.scheme == "https" else 80)


def parse_retry_after(value: str | None) -> float | None:
    """Seconds from a ``Retry-After`` header (a number of seconds or an HTTP date); None if absent
    or unreadable."""
    if not value:
        return None
    try:
        v = float(value)
    except ValueError:
        try:
            when = email.utils.parsedate_to_datetime(value)
        except (TypeError, ValueError, IndexError):
            return None
        if when is None:
            return None
        v = when.timestamp() - time.time()
    return max(0.0, v) if math.isfinite(v) else None


_parse_retry_after = parse_retry_after  # the name it had


class HttpClient:
    """JSON over HTTP with one deadline per call, retries within it, capped bodies and no
    redirects; see the module docstring."""

    def __init__(
        self,
        base_url: str,
        *,
        api_key_env: str | None = None,
        timeout: float = 30.0,
        retries: int = 3,
        backoff: float = 0.5,
        max_backoff: float = 8.0,
        max_retry_after: float = 30.0,
        max_body_bytes: int = MAX_BODY_BYTES,
        headers: dict[str, str] | None = None,
        sleep: Callable[[float], None] = time.sleep,
    ):
        from uamcts.models.options import secret_name

        parts = urllib.parse.urlsplit(base_url or "") if isinstance(base_url, str) else None
        if parts is None or parts.scheme not in ("http", "https") or not parts.netloc:
            raise ConfigError(f"endpoint must be an http(s) URL, got {base_url!r}")
        if parts.username or parts.password:
            raise ConfigError("credentials in the endpoint URL are not allowed; use api_key_env")
        if parts.fragment:
            raise ConfigError(f"the endpoint URL takes no fragment, got {base_url!r}")
        for name, _ in urllib.parse.parse_qsl(parts.query, keep_blank_values=True):
            if secret_name(name) or name.lower() in _SECRET_QUERY:
                raise ConfigError(f"query parameter {name!r} of the endpoint URL would carry a secret into "
                                  "logs and results; use api_key_env (the NAME of an environment variable)")
        for name, v in (("timeout", timeout), ("backoff", backoff), ("max_backoff", max_backoff),
                        ("max_retry_after", max_retry_after)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ConfigError(f"{name} must be a finite number >= 0, got {v!r}")
        if timeout <= 0:
            raise ConfigError(f"timeout must be > 0, got {timeout!r}")
        for name, v in (("retries", retries), ("max_body_bytes", max_body_bytes)):
            if isinstance(v, bool) or not isinstance(v, int) or v < (0 if name == "retries" else 1):
                raise ConfigError(f"{name} must be an integer >= {0 if name == 'retries' else 1}, got {v!r}")
        if api_key_env is not None:
            check_env_name("api_key_env", api_key_env)
            if not os.environ.get(api_key_env):
                raise ConfigError(f"environment variable {api_key_env} (the API key) is not set")
        for k in headers or {}:
            if secret_name(k):
                raise ConfigError(f"header {k!r} would carry a secret; pass the API key through api_key_env "
                                  "(the NAME of an environment variable)")
        # a query (Azure's api-version=...) goes after the path of each request
        self._query = parts.query
        self.base_url = urllib.parse.urlunsplit(parts._replace(query="")).rstrip("/")
        self.api_key_env = api_key_env
        self.timeout = float(timeout)
        self.retries = int(retries)
        self.backoff = float(backoff)
        self.max_backoff = float(max_backoff)
        self.max_retry_after = float(max_retry_after)
        self.max_body_bytes = int(max_body_bytes)
        self._headers = dict(headers or {})
        self._sleep = sleep
        self._parts = urllib.parse.urlsplit(self.base_url)
        self._proxy = None if is_loopback(self.base_url) else _env_proxy(self._parts.scheme,
                                                                           self._parts.hostname or "")
        self._context = ssl.create_default_context() if self._parts.scheme == "https" else None
        self.stats: dict[str, int] = {"requests": 0, "attempts": 0, "retries": 0, "failures": 0}

    # -- key handling: read at use, never kept ---------------------------------------------
    def _key(self) -> str | None:
        return os.environ.get(self.api_key_env) if self.api_key_env else None

    def _redact(self, text: str) -> str:
        key = self._key()
        if key:
            text = text.replace(key, "***")
        return text

    def __repr__(self) -> str:
        key = "none"
        if self.api_key_env:
            key = f"${self.api_key_env} ({'set' if self._key() else 'unset'})"
        return (
            f"HttpClient(base_url={self.base_url!r}, api_key={key}, timeout={self.timeout}, "
            f"retries={self.retries})"
        )

    __str__ = __repr__

    # -- requests ----------------------------------------------------------------------------
    def post_json(self, path: str, payload: dict[str, Any], *, deadline: float | None = None) -> dict[str, Any]:
        return self.request("POST", path, payload, deadline=deadline)

    def get_json(self, path: str, *, deadline: float | None = None) -> dict[str, Any]:
        return self.request("GET", path, None, deadline=deadline)

    def deadline(self) -> float:
        """A deadline ``timeout`` seconds from now (``time.monotonic`` time), to share between
        the requests of one question."""
        return time.monotonic() + self.timeout

    def request(self, method: str, path: str, payload: dict[str, Any] | None, *,
                deadline: float | None = None) -> dict[str, Any]:
        """One JSON answer within ``timeout`` (or by ``deadline``, a ``time.monotonic`` time,
        when that is sooner), retries included; :class:`HttpError` otherwise."""
        url = self.base_url + "/" + path.lstrip("/") + (f"?{self._query}" if self._query else "")
        data = None if payload is None else json.dumps(payload).encode()
        end = time.monotonic() + self.timeout
        if deadline is not None:
            end = min(end, deadline)
        self.stats["requests"] += 1
        last: HttpError | None = None
        for attempt in range(self.retries + 1):
            if attempt:
                assert last is not None
                delay = min(self.max_backoff, self.backoff * 2 ** (attempt - 1))
                delay += random.uniform(0, 0.1 * delay)
                left = end - time.monotonic()
                if last.kind == "http_429" and last.retry_after is not None:
                    if last.retry_after > min(self.max_retry_after, left):
                        break  # the server asks for longer than this call may wait
                    delay = max(delay, last.retry_after)
                if delay >= left:
                    break  # no attempt could start before the deadline
                self.stats["retries"] += 1
                log.debug("retrying %s %s in %.2fs after %s", method, url, delay, last.kind)
                self._sleep(delay)
            if time.monotonic() >= end:
                last = last or HttpError("timeout", f"no answer within {self.timeout}s: {url}")
                break
            self.stats["attempts"] += 1
            try:
                return self._once(method, url, data, end)
            except HttpError as e:
                last = e
                if e.kind not in RETRIED_KINDS:
                    break
        self.stats["failures"] += 1
        assert last is not None
        log.warning("%s %s failed (%s): %s", method, url, last.kind, last)
        raise last

    def _connection(self, deadline: float):
        p = self._parts
        host = p.hostname or ""
        if p.scheme == "https":
            if self._proxy:
                conn = _HTTPSConnection(*self._proxy, deadline=deadline, context=self._context)
                conn.set_tunnel(host, p.port)
            else:
                conn = _HTTPSConnection(host, p.port, deadline=deadline, context=self._context)
            return conn, False
        if self._proxy:
            return _HTTPConnection(*self._proxy, deadline=deadline), True
        return _HTTPConnection(host, p.port, deadline=deadline), False

    def _once(self, method: str, url: str, data: bytes | None, deadline: float) -> dict[str, Any]:
        headers = {"Accept": "application/json", **self._headers}
        if data is not None:
            headers["Content-Type"] = "application/json"
        key = self._key()
        if key:
            headers["Authorization"] = f"Bearer {key}"
        conn, absolute = self._connection(deadline)
        parts = urllib.parse.urlsplit(url)
        target = url if absolute else (parts.path or "/") + (f"?{parts.query}" if parts.query else "")
        resp = None
        try:
            try:
                conn.request(method, target, body=data, headers=headers)
                resp = conn.getresponse()
                status = resp.status
                if 300 <= status < 400:
                    where = self._redact(resp.getheader("Location") or "(no Location)")[:200]
                    raise HttpError("redirect", f"HTTP {status} from {url} redirects to {where}; redirects are "
                                    "not followed (they would carry the key): configure the final URL",
                                    status)
                body = self._read_body(resp, url)
            except HttpError:
                raise
            except (TimeoutError, socket.timeout):
                raise HttpError("timeout", f"no complete answer within {self.timeout}s: {url}") from None
            except http.client.IncompleteRead as e:
                raise HttpError("incomplete", f"the answer from {url} was cut short "
                                f"({len(e.partial)} bytes, then the connection closed)") from None
            except http.client.RemoteDisconnected:
                raise HttpError("connection", f"{url} closed the connection without an answer") from None
            except (http.client.HTTPException, ValueError) as e:  # not HTTP: bad status line, ...
                raise HttpError("protocol", f"the answer from {url} is not HTTP: "
                                f"{self._redact(type(e).__name__ + ': ' + str(e))[:160]}") from None
            except ssl.SSLError as e:
                raise HttpError("connection", f"TLS with {url} failed: {self._redact(str(e))[:160]}") from None
            except OSError as e:  # refused, reset, unreachable, DNS
                raise HttpError("connection", f"cannot reach {url}: {self._redact(str(e))[:160]}") from None
        finally:
            if resp is not None:
                resp.close()
            conn.close()
            if conn.deadline_sock is not None:
                conn.deadline_sock.hard_close()
        if status >= 400:
            snippet = self._redact(body[:300].decode("utf-8", "replace")).strip()[:200]
            kind = "http_429" if status == 429 else "http_5xx" if status >= 500 else "http_4xx"
            retry_after = parse_retry_after(resp.getheader("Retry-After")) if status == 429 else None
            raise HttpError(kind, f"HTTP {status} from {url}: {snippet}", status, retry_after)
        try:
            out = json.loads(body)
        except (ValueError, UnicodeDecodeError, RecursionError):
            raise HttpError("bad_json", f"answer from {url} is not JSON: "
                            f"{self._redact(repr(body[:80]))}") from None
        if not isinstance(out, dict):
            raise HttpError("bad_json", f"answer from {url} is not a JSON object")
        return out

    def _read_body(self, resp: http.client.HTTPResponse, url: str) -> bytes:
        """The body, read in chunks (each within the deadline), at most ``max_body_bytes``."""
        length = None
        raw = resp.getheader("Content-Length")
        if raw is not None:
            try:
                length = int(raw)
            except ValueError:
                raise HttpError("protocol", f"the answer from {url} has a bad Content-Length") from None
            if length > self.max_body_bytes:
                raise HttpError("too_large", f"the answer from {url} announces {length} bytes; at most "
                                f"{self.max_body_bytes} are read (max_body_bytes)")
        chunks: list[bytes] = []
        total = 0
        while True:
            chunk = resp.read(_READ_CHUNK)
            if not chunk:
                break
            total += len(chunk)
            if total > self.max_body_bytes:
                raise HttpError("too_large", f"the answer from {url} is longer than {self.max_body_bytes} "
                                "bytes (max_body_bytes)")
            chunks.append(chunk)
        if length is not None and total < length:
            raise HttpError("incomplete", f"the answer from {url} was cut short ({total} of {length} bytes)")
        return b"".join(chunks)


# -- OpenAI-compatible chat completions -------------------------------------------------------


def png_data_url(rgb) -> str:
    """An ``uint8[H, W, 3]`` frame as a ``data:image/png;base64,...`` URL."""
    import base64
    import io

    import numpy as np

    arr = np.ascontiguousarray(np.asarray(rgb, dtype=np.uint8))
    try:
        from PIL import Image

        buf = io.BytesIO()
        Image.fromarray(arr, "RGB").save(buf, format="PNG")
        data = buf.getvalue()
    except ImportError:  # pragma: no cover - Pillow comes with matplotlib and imageio
        import cv2

        ok, enc = cv2.imencode(".png", arr[:, :, ::-1])
        if not ok:
            raise BackendError("cannot encode the frame as PNG") from None
        data = enc.tobytes()
    return "data:image/png;base64," + base64.b64encode(data).decode("ascii")


def user_message(text: str, rgb=None) -> dict[str, Any]:
    """A user message: plain text, or text and the frame as an ``image_url`` part."""
    if rgb is None:
        return {"role": "user", "content": text}
    return {
        "role": "user",
        "content": [
            {"type": "text", "text": text},
            {"type": "image_url", "image_url": {"url": png_data_url(rgb)}},
        ],
    }


class ChatClient:
    """``POST {base_url}/chat/completions`` of any OpenAI-compatible server.

    ``base_url`` includes the version prefix, e.g. ``https://api.openai.com/v1`` or
    ``http://127.0.0.1:8080/v1``. There is no default endpoint: nothing touches the network
    unless one is configured.
    """

    def __init__(self, base_url: str, model: str, *, api_key_env: str | None = None, **http_kw: Any):
        if not model:
            raise ConfigError("an OpenAI-compatible backend needs a model name")
        self.model = model
        self.http = HttpClient(base_url, api_key_env=api_key_env, **http_kw)

    def __repr__(self) -> str:
        return f"ChatClient(model={self.model!r}, http={self.http!r})"

    def complete(self, messages: list[dict[str, Any]], *, deadline: float | None = None,
                 **params: Any) -> dict[str, Any]:
        payload = {"model": self.model, "messages": messages, **params}
        resp = self.http.post_json("chat/completions", payload, deadline=deadline)
        choices = resp.get("choices")
        if not isinstance(choices, list) or not choices:
            if isinstance(resp.get("error"), (dict, str)):
                raise HttpError("api_error",
                                f"the server answered an error: {self.http._redact(str(resp['error']))[:200]}")
            raise HttpError("malformed", "the answer has no choices")
        return resp

    def samples(
        self, messages: list[dict[str, Any]], k: int, *, supports_n: bool, seed: int = 0,
        deadline: float | None = None, **params: Any
    ) -> list[dict[str, Any]]:
        """``k`` choices: one request with ``n=k`` where supported, else a loop over seeds.

        A server that ignores ``n`` and returns fewer choices is topped up by the seed loop. All
        the requests share one deadline (``timeout`` from the first, unless ``deadline`` is
        given): k slow answers cost one timeout, not k.
        """
        if deadline is None:
            deadline = self.http.deadline()
        choices: list[dict[str, Any]] = []
        if supports_n and k > 1:
            resp = self.complete(messages, n=k, seed=seed, deadline=deadline, **params)
            choices += [c for c in resp["choices"] if isinstance(c, dict)][:k]
        i = len(choices)
        while len(choices) < k:
            resp = self.complete(messages, seed=seed + i, deadline=deadline, **params)
            choices.append(resp["choices"][0])
            i += 1
        return choices


def choice_text(choice: dict[str, Any]) -> str:
    """The text of one choice; a refusal or a content filter is an HttpError of kind ``refusal``."""
    msg = choice.get("message") or {}
    if not isinstance(msg, dict):
        raise HttpError("malformed", "a choice has no message object")
    if msg.get("refusal") or choice.get("finish_reason") == "content_filter":
        raise HttpError("refusal", f"the model refused: {str(msg.get('refusal'))[:120]}")
    content = msg.get("content")
    if isinstance(content, list):  # some servers answer content parts
        content = "".join(p.get("text", "") for p in content if isinstance(p, dict))
    if not isinstance(content, str):
        raise HttpError("malformed", "a choice has no text content")
    return content
