"""Rejected inputs logged once per kind of reason per second (numbers stripped from the
reason), so that one fault repeating at the input rate cannot hide the log of another;
:func:`gate_passed`: the outcome of an input gate reported alike by every node."""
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


def gate_passed(what: str, why: str, note: str, reject, logger) -> bool:
    """True if an input gate accepted ``what`` (``why`` empty; its ``note``, if any, logged
    as a warning on ``logger``), else False after ``reject(what, why)``."""
    if why:
        reject(what, why)
        return False
    if note:
        logger.warning(f'{what}: {note}')
    return True
