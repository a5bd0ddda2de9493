"""The conformance kit: the checks every plugin of a space must pass, shipped with mlauvv.

A plugin distribution runs them in its own tests, like scikit-learn's ``check_estimator``::

    from mlauvv.testing import check_plugin, parametrize_with_checks

    def test_laplace_conforms():
        check_plugin("edges", "laplace")          # raises ConformanceError naming each failure

    @parametrize_with_checks([("edges", "laplace")])
    def test_each_check(check):                   # one pytest case per check
        check()

The checks use small synthetic inputs made here (no data files). A check that cannot run in
this environment (a back end whose tool is missing) is skipped, and a check of a role method a
landing plugin does not have does not apply.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

from mlauvv.framework.core.registry import Registries, registries
from mlauvv.testing._base import CheckSkipped, ConformanceError, Context, check, expect, raises
from mlauvv.testing._kit import PluginCheck, checks_for, spaces_with_checks

__all__ = [
    "CheckSkipped",
    "ConformanceError",
    "Context",
    "PluginCheck",
    "check",
    "check_plugin",
    "expect",
    "parametrize_with_checks",
    "plugin_checks",
    "raises",
]


def plugin_checks(
    plugins: Iterable[tuple[str, str]] | str | None = None, *, regs: Registries | None = None
) -> list[PluginCheck]:
    """The checks of ``plugins``: ``(space, name)`` pairs, a space name (all its plugins) or
    None (every registered plugin of every space that has checks)."""
    regs = regs or registries()
    if plugins is None:
        plugins = [(s, n) for s in spaces_with_checks() for n in regs.get(s).names()]
    elif isinstance(plugins, str):
        plugins = [(plugins, n) for n in regs.get(plugins).names()]
    return [c for space, name in plugins for c in checks_for(space, name, regs)]


def check_plugin(space: str, name: str, *, regs: Registries | None = None) -> dict[str, str]:
    """Run every check of plugin ``name`` of ``space``; raise :class:`ConformanceError`
    naming each failed check. Returns ``{check: "passed" | "skipped: <why>"}``."""
    outcome: dict[str, str] = {}
    failures: list[str] = []
    checks = list(checks_for(space, name, regs))
    if not checks:
        raise ConformanceError(f"no conformance checks for space {space!r}")
    for c in checks:
        try:
            c.run()
        except CheckSkipped as exc:
            outcome[c.check_name] = f"skipped: {exc}"
        except Exception as exc:  # a check fails by any exception, not only AssertionError
            failures.append(f"{c.check_name}: {type(exc).__name__}: {exc}")
            outcome[c.check_name] = "failed"
        else:
            outcome[c.check_name] = "passed"
    if failures:
        raise ConformanceError(
            f"{space} plugin {name!r} fails {len(failures)} of {len(checks)} checks:\n  "
            + "\n  ".join(failures)
        )
    return outcome


def parametrize_with_checks(
    plugins: Sequence[tuple[str, str]] | str | None = None, *, regs: Registries | None = None
) -> Any:
    """A ``pytest.mark.parametrize`` over the checks of ``plugins`` (see :func:`plugin_checks`),
    with argument name ``check`` and ids ``space:name:check``."""
    import pytest

    cases = plugin_checks(plugins, regs=regs)
    return pytest.mark.parametrize("check", cases, ids=[c.id for c in cases])
