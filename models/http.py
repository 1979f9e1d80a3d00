"""A small, robust JSON-over-HTTP client on the standard library (urllib).

* Every request has a timeout (``timeout`` seconds for the connection and for each read).
* Connection errors, timeouts, HTTP 429 and HTTP 5xx are retried ``retries`` times with
  exponential backoff (``backoff * 2**attempt``, capped at ``max_backoff``, plus a little jitter);
  a 429's ``Retry-After`` is honoured up to ``max_retry_after`` seconds.
* Other 4xx answers and bodies that are not JSON fail at once.
* Every failure is a :class:`HttpError` (a :class:`~uamcts.errors.BackendError`) with a ``kind``:
  ``connection``, ``timeout``, ``http_429``, ``http_5xx``, ``http_4xx``, ``bad_json``. Backends
  turn it into their counted fallback; nothing here hangs or crashes the caller.
* The API key is read from the environment variable *named* in the configuration
  (``api_key_env``) at each request, sent as ``Authorization: Bearer ...``, and never stored
  in an attribute, a repr, an exception message or a log line.
* Loopback addresses bypass any HTTP proxy configured in the environment.
"""

from __future__ import annotations

import json
import logging
import os
import random
import socket
import time
import urllib.error
import urllib.parse
import urllib.request
from collections.abc import Callable
from typing import Any

from uamcts.errors import BackendError, ConfigError

log = logging.getLogger(__name__)

LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "::1", "[::1]")


class HttpError(BackendError):
    """A request failed; ``kind`` says how, ``status`` is the HTTP status where there was one."""

    def __init__(self, kind: str, message: str, status: int | None = None):
        self.kind = kind
        self.status = status
        super().__init__(message)


def is_loopback(url: str) -> bool:
    host = urllib.parse.urlsplit(url).hostname or ""
    return host in LOOPBACK_HOSTS or host.startswith("127.")


class HttpClient:
    """JSON over HTTP with timeouts, retries and backoff; see the module docstring."""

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
        headers: dict[str, str] | None = None,
        sleep: Callable[[float], None] = time.sleep,
    ):
        parts = urllib.parse.urlsplit(base_url or "")
        if parts.scheme not in ("http", "https") or not parts.netloc:
            raise ConfigError(f"endpoint must be an http(s) URL, got {base_url!r}")
        if parts.username or parts.password:
            raise ConfigError("credentials in the endpoint URL are not allowed; use api_key_env")
        if timeout <= 0 or retries < 0 or backoff < 0:
            raise ConfigError("timeout must be > 0, retries and backoff >= 0")
        if api_key_env is not None and not os.environ.get(api_key_env):
            raise ConfigError(f"environment variable {api_key_env} (the API key) is not set")
        for k in headers or {}:
            if k.lower() == "authorization":
                raise ConfigError("pass the API key through api_key_env, not a header")
        self.base_url = base_url.rstrip("/")
        self.api_key_env = api_key_env
        self.timeout = float(timeout)
        self.retries = int(retries)
        self.backoff = float(backoff)
        self.max_backoff = float(max_backoff)
        self.max_retry_after = float(max_retry_after)
        self._headers = dict(headers or {})
        self._sleep = sleep
        handlers = [urllib.request.ProxyHandler({})] if is_loopback(self.base_url) else []
        self._opener = urllib.request.build_opener(*handlers)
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
    def post_json(self, path: str, payload: dict[str, Any]) -> dict[str, Any]:
        return self.request("POST", path, payload)

    def get_json(self, path: str) -> dict[str, Any]:
        return self.request("GET", path, None)

    def request(self, method: str, path: str, payload: dict[str, Any] | None) -> dict[str, Any]:
        url = self.base_url + "/" + path.lstrip("/")
        data = None if payload is None else json.dumps(payload).encode()
        self.stats["requests"] += 1
        last: HttpError | None = None
        for attempt in range(self.retries + 1):
            if attempt:
                self.stats["retries"] += 1
                delay = min(self.max_backoff, self.backoff * 2 ** (attempt - 1))
                delay += random.uniform(0, 0.1 * delay)
                if last is not None and last.kind == "http_429" and getattr(last, "retry_after", None):
                    delay = max(delay, min(self.max_retry_after, last.retry_after))
                log.debug("retrying %s %s in %.2fs after %s", method, url, delay, last.kind)
                self._sleep(delay)
            self.stats["attempts"] += 1
            try:
                return self._once(method, url, data)
            except HttpError as e:
                last = e
                if e.kind in ("http_4xx", "bad_json"):
                    break
        self.stats["failures"] += 1
        assert last is not None
        log.warning("%s %s failed (%s): %s", method, url, last.kind, last)
        raise last

    def _once(self, method: str, url: str, data: bytes | None) -> dict[str, Any]:
        headers = {"Accept": "application/json", **self._headers}
        if data is not None:
            headers["Content-Type"] = "application/json"
        key = self._key()
        if key:
            headers["Authorization"] = f"Bearer {key}"
        req = urllib.request.Request(url, data=data, headers=headers, method=method)
        try:
            with self._opener.open(req, timeout=self.timeout) as resp:
                body = resp.read()
        except urllib.error.HTTPError as e:
            status = e.code
            try:
                snippet = self._redact(e.read(300).decode("utf-8", "replace"))
            except Exception:  # noqa: BLE001 - the body is only for the message
                snippet = ""
            kind = "http_429" if status == 429 else "http_5xx" if status >= 500 else "http_4xx"
            err = HttpError(kind, f"HTTP {status} from {url}: {snippet.strip()[:200]}", status)
            if status == 429:
                err.retry_after = _parse_retry_after(e.headers.get("Retry-After"))
            raise err from None
        except (socket.timeout, TimeoutError) as e:
            raise HttpError("timeout", f"timed out after {self.timeout}s: {url}") from e
        except urllib.error.URLError as e:
            if isinstance(e.reason, (socket.timeout, TimeoutError)):
                raise HttpError("timeout", f"timed out after {self.timeout}s: {url}") from None
            raise HttpError("connection", f"cannot reach {url}: {e.reason}") from None
        except (ConnectionError, OSError) as e:
            raise HttpError("connection", f"cannot reach {url}: {e}") from None
        try:
            out = json.loads(body)
        except (ValueError, UnicodeDecodeError):
            raise HttpError("bad_json", f"answer from {url} is not JSON: {body[:80]!r}") from None
        if not isinstance(out, dict):
            raise HttpError("bad_json", f"answer from {url} is not a JSON object")
        return out


def _parse_retry_after(value: str | None) -> float | None:
    if not value:
        return None
    try:
        return max(0.0, float(value))
    except ValueError:
        return None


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

    def complete(self, messages: list[dict[str, Any]], **params: Any) -> dict[str, Any]:
        payload = {"model": self.model, "messages": messages, **params}
        resp = self.http.post_json("chat/completions", payload)
        choices = resp.get("choices")
        if not isinstance(choices, list) or not choices:
            if isinstance(resp.get("error"), (dict, str)):
                raise HttpError("api_error", f"the server answered an error: {str(resp['error'])[:200]}")
            raise HttpError("malformed", "the answer has no choices")
        return resp

    def samples(
        self, messages: list[dict[str, Any]], k: int, *, supports_n: bool, seed: int = 0, **params: Any
    ) -> list[dict[str, Any]]:
        """``k`` choices: one request with ``n=k`` where supported, else a loop over seeds.

        A server that ignores ``n`` and returns fewer choices is topped up by the seed loop.
        """
        choices: list[dict[str, Any]] = []
        if supports_n and k > 1:
            resp = self.complete(messages, n=k, seed=seed, **params)
            choices += [c for c in resp["choices"] if isinstance(c, dict)][:k]
        i = len(choices)
        while len(choices) < k:
            resp = self.complete(messages, seed=seed + i, **params)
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
