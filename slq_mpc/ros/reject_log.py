"""Rejected inputs logged once per kind of reason per second (numbers stripped from the
reason), so that one fault repeating at the input rate cannot hide the log of another."""
from __future__ import annotations

import math
import re
import time


class RejectLog:
    """Throttles ``rejected <what>: <why>`` warnings on ``logger`` per (what, reason shape)."""

    def __init__(self, logger, period_s: float = 1.0):
        self._logger, self._period = logger, period_s
        self._last: dict = {}

    def warn(self, what: str, why: str) -> None:
        key = (what, re.sub(r'[-+.\de]+', '#', why))
        now = time.monotonic()
        if now - self._last.get(key, -math.inf) >= self._period:
            self._last[key] = now
            self._logger.warning(f'rejected {what}: {why}')
