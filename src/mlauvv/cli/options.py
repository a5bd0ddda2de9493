"""Option parsing shared by the commands."""

from __future__ import annotations

from typing import Any

from mlauvv.errors import ConfigError


def parse_params(
    items: list[str] | None, option: str, example: str = "min_inliers=8"
) -> dict[str, Any]:
    """Repeated ``NAME=VALUE`` options -> a dict; values become int, float, bool or stay text."""
    out: dict[str, Any] = {}
    for item in items or []:
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"{option} {item!r}: expected NAME=VALUE, e.g. {example}")
        value: Any = text.strip()
        if value.lower() in ("true", "false"):
            value = value.lower() == "true"
        else:
            for conv in (int, float):
                try:
                    value = conv(text)
                    break
                except ValueError:
                    continue
        out[key.strip()] = value
    return out
