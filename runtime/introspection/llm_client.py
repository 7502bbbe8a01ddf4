"""A minimal OpenAI-compatible chat-completions client on the standard library.

POST {endpoint}/chat/completions with {"model", "messages", "temperature", "max_tokens",
"response_format": {"type": "json_object"} (unless json_mode is off)} and an "Authorization: Bearer <key>" header when
the environment variable named by introspection.api_key_env is set. The key is read at call
time, never logged, and scrubbed from every error message (servers sometimes echo headers).
Every failure (connection, timeout, HTTP status, a body that is not a chat completion)
raises LlmError with a clear, redacted message; callers fall back to rule-based repair.
Blocking by design: run it in an executor (Introspector.repair_async does).
"""
from __future__ import annotations

import json
import logging
import os
import socket
import urllib.error
import urllib.request
from typing import Any, Dict, List, Optional

log = logging.getLogger(__name__)

MAX_BODY = 1 << 20


class LlmError(RuntimeError):
    pass


class ChatClient:
    def __init__(self, endpoint: str, model: str, api_key_env: str = "GRIP_LLM_API_KEY",
                 timeout_s: float = 10.0, max_tokens: int = 400,
                 temperature: float = 0.0, json_mode: bool = True) -> None:
        if not endpoint.startswith(("http://", "https://")):
            raise ValueError("introspection.endpoint: got %r, expected an http:// or https:// "
                             "base URL such as http://127.0.0.1:8000/v1" % (endpoint,))
        if not model:
            raise ValueError("introspection.model: expected a model name")
        if not timeout_s > 0:
            raise ValueError("introspection.timeout_s: got %r, expected > 0" % (timeout_s,))
        self.url = endpoint.rstrip("/") + "/chat/completions"
        self.model = model
        self.api_key_env = api_key_env
        self.timeout_s = float(timeout_s)
        self.max_tokens = int(max_tokens)
        self.temperature = float(temperature)
        self.json_mode = bool(json_mode)

    @classmethod
    def from_config(cls, cfg: Any) -> "ChatClient":
        return cls(cfg.endpoint, cfg.model, cfg.api_key_env, cfg.timeout_s, cfg.max_tokens,
                   cfg.temperature, cfg.json_mode)

    def _key(self) -> Optional[str]:
        key = os.environ.get(self.api_key_env) if self.api_key_env else None
        return key or None

    def _redact(self, text: str, key: Optional[str]) -> str:
        if key:
            text = text.replace(key, "***")
        return text

    def complete(self, messages: List[Dict[str, str]]) -> str:
        """The assistant message content of one chat completion."""
        key = self._key()
        req_doc: Dict[str, Any] = {"model": self.model, "messages": messages,
                                   "temperature": self.temperature,
                                   "max_tokens": self.max_tokens}
        if self.json_mode:
            req_doc["response_format"] = {"type": "json_object"}
        body = json.dumps(req_doc).encode("utf-8")
        headers = {"Content-Type": "application/json", "Accept": "application/json"}
        if key:
            headers["Authorization"] = "Bearer " + key
        req = urllib.request.Request(self.url, data=body, headers=headers, method="POST")
        log.debug("LLM request to %s (model %s, %d messages, key %s)", self.url, self.model,
                  len(messages), "set" if key else "not set")
        try:
            with urllib.request.urlopen(req, timeout=self.timeout_s) as resp:
                raw = resp.read(MAX_BODY + 1)
        except urllib.error.HTTPError as exc:
            try:
                detail = exc.read(300).decode("utf-8", "replace")
            except Exception:  # noqa: BLE001 - the status is what matters
                detail = ""
            raise LlmError(self._redact("HTTP %d %s from %s: %s" % (
                exc.code, exc.reason, self.url, detail.strip() or "(no body)"), key)) from None
        except (socket.timeout, TimeoutError):
            raise LlmError("no answer from %s within %.1f s" % (self.url, self.timeout_s)) \
                from None
        except urllib.error.URLError as exc:
            if isinstance(exc.reason, (socket.timeout, TimeoutError)):
                raise LlmError("no answer from %s within %.1f s" % (self.url, self.timeout_s)) \
                    from None
            raise LlmError(self._redact("cannot reach %s: %s" % (self.url, exc.reason), key)) \
                from None
        except (OSError, ValueError) as exc:
            raise LlmError(self._redact("request to %s failed: %s" % (self.url, exc), key)) \
                from None
        if len(raw) > MAX_BODY:
            raise LlmError("answer from %s is larger than %d bytes" % (self.url, MAX_BODY))
        try:
            doc = json.loads(raw.decode("utf-8"))
            content = doc["choices"][0]["message"]["content"]
        except (UnicodeDecodeError, json.JSONDecodeError):
            raise LlmError(self._redact("%s did not return JSON: %r" % (self.url, raw[:120]),
                                        key)) from None
        except (KeyError, IndexError, TypeError):
            raise LlmError(self._redact("%s returned JSON that is not a chat completion "
                                        "(expected choices[0].message.content): %r"
                                        % (self.url, raw[:160]), key)) from None
        if not isinstance(content, str):
            raise LlmError("choices[0].message.content from %s: got %s, expected a string"
                           % (self.url, type(content).__name__))
        return content
