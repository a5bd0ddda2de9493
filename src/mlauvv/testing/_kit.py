"""The checks of a plugin, found by space and ready to run."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from dataclasses import dataclass

from mlauvv.framework.core.registry import Registries, registries
from mlauvv.testing._base import _CHECKS, Check, CheckSkipped, Context


def checks_for(space: str, name: str, regs: Registries | None = None) -> Iterator[PluginCheck]:
    """The checks that apply to plugin ``name`` of ``space``, ready to call."""
    _load_checks()
    regs = regs or registries()
    regs.get(space)[name]  # UnknownPluginError listing the valid names
    ctx = Context(space, name, regs)
    for check_name, fn, applies in _CHECKS.get(space, []):
        if applies(ctx):
            yield PluginCheck(ctx, check_name, fn)


def spaces_with_checks() -> list[str]:
    _load_checks()
    return list(_CHECKS)


def _load_checks() -> None:
    # Importing the check modules registers their checks (once); selector checks import
    # scikit-learn, so they load only when asked for.
    from mlauvv.testing import (  # noqa: F401
        checks_flights,
        checks_images,
        checks_landing,
        checks_motion,
    )

    if "selectors" not in _CHECKS:
        from mlauvv.testing import checks_selectors  # noqa: F401


@dataclass(frozen=True)
class PluginCheck:
    """One check of one plugin: call it to run it (under pytest a skip becomes a pytest skip)."""

    context: Context
    check_name: str
    fn: Check

    @property
    def id(self) -> str:
        return f"{self.context.space}:{self.context.name}:{self.check_name}"

    def run(self) -> None:
        """Run the check: returns, raises :class:`AssertionError`, or :class:`CheckSkipped`."""
        self.fn(self.context)

    def __call__(self) -> None:
        try:
            self.run()
        except CheckSkipped as exc:
            pytest = sys.modules.get("pytest")
            if pytest is None:
                raise
            pytest.skip(str(exc))

    def __repr__(self) -> str:
        return self.id
