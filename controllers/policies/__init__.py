"""Policies flown by ``fly`` and the registry of its subcommands.

Adding a controller to ``fly`` is one registration::

    register(PolicyEntry(name="smp", help="...", add_arguments=add_args, build=build))

in a module listed in :data:`BUILTIN_MODULES` (imported lazily by the CLI). ``add_arguments``
adds the policy's own options to its subparser (the link, log and safety options are common to
all subcommands); ``build(args)`` returns a :class:`~controllers.policies.base.Policy`.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import dataclass

from .base import AttitudeThrust, Policy

__all__ = ["BUILTIN_MODULES", "AttitudeThrust", "Policy", "PolicyEntry", "register", "registry"]

#: Modules that register subcommands when imported.
BUILTIN_MODULES: list[str] = ["controllers.policies.pid_cli", "controllers.policies.smp"]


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


def registry() -> dict[str, PolicyEntry]:
    import importlib

    for mod in BUILTIN_MODULES:
        importlib.import_module(mod)
    return dict(_REGISTRY)
