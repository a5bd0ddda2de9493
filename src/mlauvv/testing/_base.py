"""What a check is: the space registry of checks, what a check sees, how it fails or skips."""

from __future__ import annotations

import re
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

from mlauvv.errors import MlauvvError, PluginError
from mlauvv.framework.core.registry import Registries


class CheckSkipped(Exception):
    """A check that cannot run here (a back end whose tool is missing, a role not played)."""


class ConformanceError(MlauvvError, AssertionError):
    """One or more checks failed; the message names each plugin, check and reason."""


@dataclass(frozen=True)
class Context:
    """What a check gets: the plugin's space and name and the registries it lives in."""

    space: str
    name: str
    registries: Registries

    @property
    def factory(self) -> Any:
        return self.registries.get(self.space)[self.name].factory

    def make(self, **params: Any) -> Any:
        """A fresh plugin object; a plugin that cannot be built here skips the check."""
        try:
            return self.registries.get(self.space).create(self.name, **params)
        except PluginError as exc:  # e.g. a simulator back end whose tool is not installed
            raise CheckSkipped(f"{self.space} {self.name!r} unavailable here: {exc}") from exc

    def call(self, fn: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
        """``fn(*args, **kwargs)``, a plugin's missing back end (PluginError) skipping the check."""
        try:
            return fn(*args, **kwargs)
        except PluginError as exc:
            raise CheckSkipped(f"{self.space} {self.name!r} unavailable here: {exc}") from exc


Check = Callable[[Context], None]

# space -> [(check name, check, applies(ctx) -> bool)]
_CHECKS: dict[str, list[tuple[str, Check, Callable[[Context], bool]]]] = {}


def check(space: str, *, role: str | None = None) -> Callable[[Check], Check]:
    """Register a check of ``space``; with ``role``, only for plugins having that method."""

    def applies(ctx: Context) -> bool:
        return role is None or callable(getattr(ctx.factory, role, None))

    def deco(fn: Check) -> Check:
        _CHECKS.setdefault(space, []).append((fn.__name__, fn, applies))
        return fn

    return deco


def expect(condition: Any, message: str) -> None:
    """Fail the check with ``message`` unless ``condition`` holds."""
    if not condition:
        raise AssertionError(message)


@contextmanager
def raises(exc_type: type[BaseException], *, match: str | None = None) -> Iterator[None]:
    """Fail unless the block raises ``exc_type`` (whose text matches regex ``match``)."""
    try:
        yield
    except exc_type as exc:
        if match is not None and not re.search(match, str(exc)):
            raise AssertionError(
                f"raised {type(exc).__name__} {str(exc)!r}, which does not match {match!r}"
            ) from exc
        return
    raise AssertionError(f"did not raise {exc_type.__name__}")
