"""One typed registry per space of Rice's model, filled through a single pluggy hook.

``registries()`` returns the process-wide :class:`Registries`, built on first use from the
built-in plugin modules and every entry point in group ``mlauvv``. Tests and embedding code can
build their own with :func:`build_registries`.
"""

from __future__ import annotations

import functools
import importlib
import inspect
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

import pluggy

from mlauvv.errors import ConfigError, PluginError, UnknownPluginError
from mlauvv.framework.core.hookspecs import PROJECT, MlauvvSpec

T = TypeVar("T")

BUILTIN_ORIGIN = "built-in"

# space -> (role methods, any of which a plugin instance must have; one-line description)
SPACES: dict[str, tuple[tuple[str, ...], str]] = {
    "filters": (("apply",), "image filters applied before edge extraction"),
    "edges": (("extract",), "edge extractors: gray image -> binary edge map"),
    "matchers": (("match",), "matchers: frame edges vs reference edges -> position"),
    "vo": (("estimate",), "visual odometry: displacement between consecutive frames"),
    "landing": (("estimate", "detect", "track"), "landing: stereo distance, safe areas, trackers"),
    "features": (("extract",), "feature extractors: image -> feature vector for selectors"),
    "selectors": (("predict",), "selectors: features -> pipeline (scikit-learn estimators)"),
    "fusers": (("update",), "fusers: filters combining odometry and absolute fixes"),
    "flights": (
        ("source", "read_poses", "sequence"),
        "flight data: flight sources, pose logs, landing sequences (accepts + one role method)",
    ),
}


@dataclass(frozen=True)
class PluginInfo(Generic[T]):
    """A registered plugin: how to make it and where it came from.

    ``target`` is the factory itself or ``"module:attribute"``, imported on first use of
    :attr:`factory`, so that listing plugins does not import a heavy dependency (scikit-learn
    for the selectors).
    """

    space: str
    name: str
    target: Callable[..., T] | str
    description: str
    origin: str
    role_methods: tuple[str, ...] = ()

    @functools.cached_property
    def factory(self) -> Callable[..., T]:
        if not isinstance(self.target, str):
            return self.target
        modname, _, attr = self.target.partition(":")
        try:
            obj: Any = importlib.import_module(modname)
            for part in attr.split("."):
                obj = getattr(obj, part)
        except (ImportError, AttributeError) as exc:
            raise PluginError(
                f"{self.space} plugin {self.name!r} from {self.origin}: cannot import "
                f"{self.target!r}: {exc}"
            ) from exc
        _check_factory(self, obj)
        return obj

    @property
    def builtin(self) -> bool:
        return self.origin == BUILTIN_ORIGIN


def _check_factory(info: PluginInfo[Any], factory: Any) -> None:
    """A factory must be callable, and a class must have one of the space's role methods;
    a class is given the name it is registered under (the registry is that name's source)."""
    if not callable(factory):
        raise PluginError(f"{info.space} plugin {info.name!r} from {info.origin}: not callable")
    if not inspect.isclass(factory):
        return
    if not any(callable(getattr(factory, m, None)) for m in info.role_methods):
        raise PluginError(
            f"{info.space} plugin {info.name!r} from {info.origin}: class "
            f"{factory.__name__} lacks the role method "
            f"{' or '.join(repr(m) for m in info.role_methods)}"
        )
    if not factory.__dict__.get("name"):
        # A class carries the name it was first registered under (built-ins register first),
        # so that directly built objects, scikit-learn clones and error messages know it too.
        try:
            factory.name = info.name
        except (AttributeError, TypeError):  # a class that refuses new attributes
            pass


class Registry(Mapping[str, PluginInfo[T]]):
    """A read-only mapping ``name -> PluginInfo`` for one space, with checked construction."""

    def __init__(self, space: str, role_methods: tuple[str, ...], description: str = ""):
        self.space = space
        self.role_methods = role_methods
        self.description = description
        self._entries: dict[str, PluginInfo[T]] = {}

    def _add(self, info: PluginInfo[T]) -> None:
        if not isinstance(info.name, str) or not info.name or "+" in info.name:
            raise PluginError(
                f"{self.space}: plugin name {info.name!r} from {info.origin} must be a non-empty "
                "string without '+'"
            )
        if info.name in self._entries:
            prev = self._entries[info.name]
            raise PluginError(
                f"{self.space} plugin {info.name!r} is registered twice: by {prev.origin} and "
                f"by {info.origin}"
            )
        if not isinstance(info.target, str):
            _check_factory(info, info.target)
        elif ":" not in info.target:
            raise PluginError(
                f"{self.space} plugin {info.name!r} from {info.origin}: a lazy factory is "
                f"'module:attribute', got {info.target!r}"
            )
        self._entries[info.name] = info

    def __getitem__(self, name: str) -> PluginInfo[T]:
        try:
            return self._entries[name]
        except (KeyError, TypeError):
            raise UnknownPluginError(self.space, str(name), sorted(self._entries)) from None

    def __iter__(self) -> Iterator[str]:
        return iter(sorted(self._entries))

    def __len__(self) -> int:
        return len(self._entries)

    def __contains__(self, name: object) -> bool:
        return name in self._entries

    def names(self) -> list[str]:
        return sorted(self._entries)

    def providers(self, method: str) -> list[Any]:
        """Default instances of the plugins having ``method``, in the order to ask them:
        third-party before built-in, then higher ``priority`` (a class attribute, default 0)
        first, then by name. How ``flights`` finds the reader of a spec: the first that
        ``accepts`` it wins, so a plugin can take a format over from a built-in fallback."""
        infos = [i for i in self._entries.values() if callable(getattr(i.factory, method, None))]
        # (resolving the factories imports lazy ones: flights readers are all light)
        infos.sort(key=lambda i: (i.builtin, -getattr(i.factory, "priority", 0), i.name))
        return [self.create(i.name) for i in infos]

    def create(self, name: str, **params: Any) -> T:
        """Instantiate plugin ``name`` with keyword ``params`` and check it can play its role."""
        info = self[name]
        _check_number_params(self.space, name, info.factory, params)
        try:
            obj = info.factory(**params)
        except TypeError as exc:
            raise ConfigError(
                f"{self.space} plugin {name!r}: bad parameters {params}: {exc}"
            ) from exc
        if not any(callable(getattr(obj, m, None)) for m in self.role_methods):
            raise PluginError(
                f"{self.space} plugin {name!r} from {info.origin}: {type(obj).__name__} object "
                f"lacks the role method {' or '.join(repr(m) for m in self.role_methods)}"
            )
        if getattr(obj, "name", None) != name:
            try:  # an alias of a class registered under another name, or a factory function
                obj.name = name  # type: ignore[attr-defined]
            except (AttributeError, TypeError):
                pass
        return obj


def _check_number_params(space: str, name: str, factory: Any, params: Mapping[str, Any]) -> None:
    """A parameter whose default is a number must not be given text, a list or a mapping (as a
    mistyped ``--param k=abc`` or JSON ``{"k": "8"}`` would give): it would fail only later,
    inside the plugin, as a ``TypeError`` on the first frame."""
    try:
        sig = inspect.signature(factory)
    except (TypeError, ValueError):
        return
    for key, value in params.items():
        p = sig.parameters.get(key)
        if p is None or p.default is inspect.Parameter.empty:
            continue
        number_default = isinstance(p.default, int | float) and not isinstance(p.default, bool)
        if number_default and isinstance(value, str | bytes | list | tuple | dict):
            raise ConfigError(
                f"{space} plugin {name!r}: parameter {key!r} must be a number, got {value!r}"
            )


class Registrar:
    """What a ``mlauvv_register`` hook receives: ``add(space, name, factory, description)``."""

    def __init__(self, registries: Registries, origin: str):
        self._registries = registries
        self.origin = origin

    def add(
        self, space: str, name: str, factory: Callable[..., Any] | str, description: str = ""
    ) -> None:
        """Register ``factory`` (a class or callable, or ``"module:attribute"`` to import it
        only when first used) under ``name`` in ``space``."""
        reg = self._registries.get(space)
        info = PluginInfo(space, name, factory, description, self.origin, reg.role_methods)
        if not description:  # a lazy factory without a description is imported to read one
            info = PluginInfo(
                space, name, factory, _first_doc_line(info.factory), self.origin, reg.role_methods
            )
        reg._add(info)


def _first_doc_line(obj: Any) -> str:
    doc = inspect.getdoc(obj) or ""
    return doc.strip().splitlines()[0] if doc.strip() else ""


class Registries:
    """All registries, one attribute per space (``filters``, ``edges``, ...)."""

    def __init__(self) -> None:
        self._by_space: dict[str, Registry[Any]] = {
            space: Registry(space, methods, desc) for space, (methods, desc) in SPACES.items()
        }
        self.plugin_manager: pluggy.PluginManager | None = None

    def get(self, space: str) -> Registry[Any]:
        try:
            return self._by_space[space]
        except KeyError:
            raise UnknownPluginError("space", space, sorted(self._by_space)) from None

    def __getattr__(self, space: str) -> Registry[Any]:
        by_space = self.__dict__.get("_by_space", {})
        if space in by_space:
            return by_space[space]
        raise AttributeError(space)

    def spaces(self) -> list[str]:
        return list(self._by_space)

    def __iter__(self) -> Iterator[Registry[Any]]:
        return iter(self._by_space.values())


BUILTIN_PLUGIN_MODULES: tuple[str, ...] = (
    "mlauvv.plugins.filters",
    "mlauvv.plugins.edges",
    "mlauvv.plugins.neural_edges",
    "mlauvv.plugins.matchers",
    "mlauvv.plugins.robust_matchers",
    "mlauvv.plugins.fusion",
    "mlauvv.plugins.vo",
    "mlauvv.plugins.landing",
    "mlauvv.plugins.features",
    "mlauvv.datasets.readers",
    "mlauvv.framework.landing.readers",
    "mlauvv.plugins.lock_features",
    "mlauvv.selectors.plugin",
)
"""Modules holding the built-in ``mlauvv_register`` hooks, registered like third-party ones."""


def build_registries(
    *, load_entrypoints: bool = True, extra_plugins: Iterable[tuple[str, object]] = ()
) -> Registries:
    """Build registries from the built-in modules, entry points and ``extra_plugins``.

    ``extra_plugins`` are ``(name, module_or_object)`` pairs holding a ``mlauvv_register`` hook.
    """
    pm = pluggy.PluginManager(PROJECT)
    pm.add_hookspecs(MlauvvSpec)
    builtin_names = set()
    for modname in BUILTIN_PLUGIN_MODULES:
        pm.register(importlib.import_module(modname), name=modname)
        builtin_names.add(modname)
    if load_entrypoints:
        try:
            pm.load_setuptools_entrypoints(PROJECT)
        except Exception as exc:  # a broken third-party package must not look like ours
            raise PluginError(
                f"loading plugins of entry-point group {PROJECT!r} failed: {exc}"
            ) from exc
    for name, plugin in extra_plugins:
        pm.register(plugin, name=name)
    dists = {pm.get_name(p): d.project_name for p, d in pm.list_plugin_distinfo()}
    regs = Registries()
    regs.plugin_manager = pm
    # Call each implementation separately so that every entry knows which plugin added it.
    # Registration order (built-ins first), so a clash names the built-in as the first owner.
    for impl in pm.hook.mlauvv_register.get_hookimpls():
        pname = impl.plugin_name
        if pname in builtin_names:
            origin = BUILTIN_ORIGIN
        elif pname in dists:
            origin = f"{dists[pname]} (entry point {pname})"
        else:
            origin = pname
        try:
            impl.function(registrar=Registrar(regs, origin))
        except PluginError:
            raise
        except Exception as exc:
            raise PluginError(f"plugin {origin} failed while registering: {exc!r}") from exc
    return regs


_default: Registries | None = None


def registries() -> Registries:
    """The process-wide registries (built on first call)."""
    global _default
    if _default is None:
        _default = build_registries()
    return _default


def reset_registries() -> None:
    """Forget the process-wide registries so that the next call rebuilds them (for tests)."""
    global _default
    _default = None
