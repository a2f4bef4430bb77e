"""Policies flown by ``fly`` and the registry of its subcommands.

Adding a controller to ``fly`` is one registration::

    register(PolicyEntry(name="smp", help="...", add_arguments=add_args, build=build))

in a module listed in :data:`BUILTIN_MODULES` (imported lazily by the CLI). ``add_arguments``
adds the policy's own options to its subparser (the link, log and safety options are common to
all subcommands); ``build(args)`` returns a :class:`~controllers.policies.base.Policy`.

An installed package adds a policy without touching this project through the entry-point group
``smp_sitl.policies``: each entry point names a :class:`PolicyEntry` (see docs/policies.md and
``examples/fly_plugin_hover/``). A plug-in that fails to load is reported, by entry point, package
and error, in :func:`plugin_problems`; the other policies still work. Built-in names win.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import dataclass

from .base import AttitudeThrust, Policy, ThrustModel

__all__ = [
    "BUILTIN_MODULES", "ENTRY_POINT_GROUP", "AttitudeThrust", "Policy", "PolicyEntry",
    "ThrustModel", "plugin_problems", "register", "registry",
]  # fmt: skip

#: Modules that register subcommands when imported.
BUILTIN_MODULES: list[str] = ["controllers.policies.pid_cli", "controllers.policies.smp"]
#: The entry-point group through which installed packages add ``fly`` policies.
ENTRY_POINT_GROUP = "smp_sitl.policies"


@dataclass(frozen=True)
class PolicyEntry:
    name: str
    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    build: Callable[[argparse.Namespace], Policy]
    description: str = ""


_REGISTRY: dict[str, PolicyEntry] = {}


def register(entry: PolicyEntry) -> PolicyEntry:
    if entry.name in _REGISTRY and _REGISTRY[entry.name] is not entry:
        raise ValueError(f"fly subcommand {entry.name!r} registered twice")
    _REGISTRY[entry.name] = entry
    return entry


_PROBLEMS: dict[str, str] = {}  # entry point name -> what went wrong
_PLUGINS: set[str] = set()  # names registered from entry points


def registry() -> dict[str, PolicyEntry]:
    """The built-in policies, then the installed plug-ins (each entry point looked at once)."""
    import importlib

    for mod in BUILTIN_MODULES:
        importlib.import_module(mod)
    for ep in _entry_points():
        if ep.name in _PLUGINS or ep.name in _PROBLEMS:
            continue
        why = None
        if ep.name in _REGISTRY:
            why = f"the name {ep.name!r} is a built-in policy"
        else:
            try:
                entry = ep.load()
            except Exception as exc:  # a broken plug-in must not take fly down
                why = f"{type(exc).__name__}: {exc}"
            else:
                if not isinstance(entry, PolicyEntry):
                    why = f"{ep.value} is a {type(entry).__name__}, not a PolicyEntry"
                elif entry.name != ep.name:
                    why = f"its PolicyEntry is named {entry.name!r}"
        if why is not None:
            _PROBLEMS[ep.name] = _problem(ep, why)
            continue
        _REGISTRY[entry.name] = entry
        _PLUGINS.add(entry.name)
    return dict(_REGISTRY)


def plugin_problems() -> dict[str, str]:
    """Plug-ins that could not be loaded (after :func:`registry`): name -> message."""
    return dict(_PROBLEMS)


def plugin_origin(name: str) -> str | None:
    """``"entry point NAME of package PKG"`` for a plug-in policy, None for a built-in."""
    if name not in _PLUGINS:
        return None
    return next((_where(ep) for ep in _entry_points() if ep.name == name), None)


def _entry_points():
    from importlib.metadata import entry_points

    return entry_points(group=ENTRY_POINT_GROUP)


def _where(ep) -> str:
    dist = getattr(ep, "dist", None)
    package = dist.name if dist is not None else "?"
    return f"entry point {ep.name!r} ({ep.value}) of package {package!r}"


def _problem(ep, why: str) -> str:
    return f"plug-in policy {_where(ep)} not loaded: {why}"
