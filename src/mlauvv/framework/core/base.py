"""Base class for algorithms in the scikit-learn manner.

``__init__`` takes keyword-only parameters and only stores them; learned state ends in ``_``;
``get_params()`` returns the configuration that goes into run metadata.
"""

from __future__ import annotations

import inspect
from typing import Any

from mlauvv.errors import ConfigError


class Algorithm:
    """Mixin giving ``get_params``/``set_params``/``repr`` from the ``__init__`` signature."""

    name: str = ""
    """The registry name, set by the registry when the class is registered (for logs and errors)."""

    @classmethod
    def _param_names(cls) -> list[str]:
        sig = inspect.signature(cls.__init__)
        return [
            p.name
            for p in sig.parameters.values()
            if p.name != "self" and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)
        ]

    def get_params(self, deep: bool = False) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self._param_names()}

    def set_params(self, **params: Any) -> Algorithm:
        valid = set(self._param_names())
        for k, v in params.items():
            if k not in valid:
                raise ConfigError(
                    f"{type(self).__name__}: unknown parameter {k!r}; valid: {sorted(valid)}"
                )
            setattr(self, k, v)
        return self

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({args})"


def derived_signature(
    init: Any,
    *,
    without: tuple[str, ...] = (),
    add: tuple[inspect.Parameter, ...] = (),
    after: str | None = None,
) -> inspect.Signature:
    """The signature of a base class's ``__init__`` less ``without`` plus ``add`` (after
    parameter ``after``), for a subclass whose ``__init__(self, **params)`` forwards to it: its
    parameters are then listed once, by the base, and ``get_params`` still sees each one."""
    sig = inspect.signature(init)
    params = [p for n, p in sig.parameters.items() if n not in without]
    at = len(params) if after is None else [p.name for p in params].index(after) + 1
    return sig.replace(parameters=[*params[:at], *add, *params[at:]])
