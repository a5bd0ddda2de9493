"""Rice's criteria space: the weights that turn a performance table's columns into one cost."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mlauvv.errors import ConfigError

# criteria name -> table column; aliases accepted so that column names work too.
CRITERIA_COLUMNS: dict[str, str] = {
    "error": "error_m",
    "error_m": "error_m",
    "time_ms": "runtime_ms",
    "runtime_ms": "runtime_ms",
}


@dataclass(frozen=True)
class Criteria:
    """Weights over the performance columns: ``cost = error * error_m + time_ms * runtime_ms``."""

    error: float = 1.0
    time_ms: float = 0.0
    invalid_error_m: float | None = None
    """Error charged to an invalid fix; None: the worst finite error of the table."""

    @classmethod
    def parse(cls, text: str | None, *, invalid_error_m: float | None = None) -> Criteria:
        """Parse ``"error=1,time_ms=0.05"`` (unnamed weights default to error 1, time 0)."""
        weights = {"error_m": 1.0, "runtime_ms": 0.0}
        if text is not None and text.strip():
            seen: set[str] = set()
            for item in text.split(","):
                key, sep, value = item.partition("=")
                key = key.strip()
                if not sep or key not in CRITERIA_COLUMNS:
                    raise ConfigError(
                        f"criteria {text!r}: bad item {item.strip()!r}; expected name=weight with "
                        f"name one of {sorted(set(CRITERIA_COLUMNS))}, e.g. 'error=1,time_ms=0.05'"
                    )
                col = CRITERIA_COLUMNS[key]
                if col in seen:
                    raise ConfigError(f"criteria {text!r}: {key!r} given twice")
                seen.add(col)
                try:
                    w = float(value)
                except ValueError:
                    raise ConfigError(
                        f"criteria {text!r}: weight of {key!r} is not a number"
                    ) from None
                weights[col] = w
        crit = cls(
            error=weights["error_m"], time_ms=weights["runtime_ms"], invalid_error_m=invalid_error_m
        )
        crit.check()
        return crit

    def check(self) -> None:
        for name, w in (("error", self.error), ("time_ms", self.time_ms)):
            if not np.isfinite(w) or w < 0:
                raise ConfigError(f"criteria: weight {name} must be finite and >= 0, got {w}")
        if self.error == 0 and self.time_ms == 0:
            raise ConfigError("criteria: at least one weight must be positive")
        p = self.invalid_error_m
        if p is not None and (not np.isfinite(p) or p < 0):
            raise ConfigError(f"criteria: invalid_error_m must be finite and >= 0, got {p}")

    def __str__(self) -> str:
        return f"error={self.error:g},time_ms={self.time_ms:g}"

    def to_dict(self) -> dict[str, float | None]:
        return {
            "error": self.error,
            "time_ms": self.time_ms,
            "invalid_error_m": self.invalid_error_m,
        }
