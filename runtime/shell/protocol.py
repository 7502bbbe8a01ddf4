"""The debug shell's wire format (both ends): one request line, one response line.

Request:  the command line as typed, UTF-8, newline-terminated, at most shell.max_line
          bytes (e.g. `status`, `find red backpack`, `map --png`).
Response: one JSON object on one line:
          {"ok": true,  "text": "what a person reads", "data": {...machine-readable...}}
          {"ok": false, "error": "what was wrong", "usage": "how to ask instead"}
A connection may carry any number of requests; the server answers them in order.
"""
from __future__ import annotations

import json
from typing import Any, Dict, Optional

ENCODING = "utf-8"
GREETING_CMD = "hello"


class ProtocolError(ValueError):
    pass


def encode_request(line: str) -> bytes:
    if "\n" in line or "\r" in line:
        raise ProtocolError("a command is one line; got a line break inside %r" % line[:60])
    return (line + "\n").encode(ENCODING)


def decode_request(raw: bytes) -> str:
    try:
        return raw.decode(ENCODING).strip()
    except UnicodeDecodeError as exc:
        raise ProtocolError("the command is not UTF-8 text (%s)" % exc.reason) from None


def ok(text: str = "", data: Any = None) -> Dict[str, Any]:
    return {"ok": True, "text": text, "data": data}


def error(message: str, usage: Optional[str] = None) -> Dict[str, Any]:
    out: Dict[str, Any] = {"ok": False, "error": message}
    if usage:
        out["usage"] = usage
    return out


def encode_response(resp: Dict[str, Any]) -> bytes:
    return (json.dumps(resp, default=_jsonable, separators=(",", ":")) + "\n").encode(ENCODING)


def decode_response(raw: bytes) -> Dict[str, Any]:
    try:
        data = json.loads(raw.decode(ENCODING))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ProtocolError("the service sent something that is not a JSON line (%s)"
                            % exc) from None
    if not isinstance(data, dict) or "ok" not in data:
        raise ProtocolError("the service's answer lacks 'ok': %r" % (str(data)[:80],))
    return data


def _jsonable(obj: Any) -> Any:
    """numpy scalars and arrays, enums, dataclasses: whatever status values hold."""
    if hasattr(obj, "tolist"):
        return obj.tolist()
    if hasattr(obj, "value") and not callable(obj.value):
        return obj.value
    if hasattr(obj, "__dataclass_fields__"):
        import dataclasses
        return dataclasses.asdict(obj)
    return str(obj)
