"""Reading one vehicle parameter by name (PARAM_REQUEST_READ -> PARAM_VALUE), pure.

The request is resent every ``timeout_s`` until a value arrives, ``attempts`` times
in all; the last one is given its ``timeout_s`` too before the read is given up. A
PARAM_VALUE of that name is kept only if it is finite and ``valid`` (a forged or
corrupted value is not believed); one arriving at any time is used.
"""

from __future__ import annotations

import math
from collections.abc import Callable


def param_name(raw: str | bytes) -> str:
    """A PARAM_VALUE's param_id as text, without its NUL padding."""
    if isinstance(raw, bytes):
        raw = raw.decode(errors="replace")
    return raw.rstrip("\x00")


class ParamReader:
    def __init__(
        self, timeout_s: float, attempts: int, valid: Callable[[float], bool] = lambda _v: True
    ) -> None:
        self.timeout_s, self.attempts = timeout_s, attempts
        self.valid = valid
        self.value: float | None = None
        self.requests = 0
        self._sent_at_s = -math.inf

    def exhausted(self, now_s: float) -> bool:
        """Every request sent, the last one given its ``timeout_s`` too, and no value:
        the caller falls back or fails."""
        return (
            self.value is None
            and self.requests >= self.attempts
            and now_s - self._sent_at_s >= self.timeout_s
        )

    def on_param_value(self, name: str, param_id: str | bytes, value: float) -> bool:
        """A PARAM_VALUE: True if it is the parameter ``name`` with a usable value."""
        if param_name(param_id) != name:
            return False
        v = float(value)
        if not (math.isfinite(v) and self.valid(v)):
            return False
        self.value = v
        return True

    def request(self, now_s: float, name: str, mav, target: tuple[int, int]):  # noqa: ANN001, ANN201
        """The PARAM_REQUEST_READ due now (or None: answered, waiting, or exhausted)."""
        if self.value is not None or self.requests >= self.attempts:
            return None
        if now_s - self._sent_at_s < self.timeout_s:
            return None
        self._sent_at_s = now_s
        self.requests += 1
        return mav.param_request_read_encode(target[0], target[1], name.encode(), -1)
