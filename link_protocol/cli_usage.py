"""Usage errors of the two console programs, ``sitl`` and ``fly``, in one style.

argparse reports an unknown option of a subcommand (``sitl run x.toml --sed 3``) through the
top-level parser: the usage line shown is ``sitl``'s, not ``sitl run``'s, and it suggests
nothing. :class:`SubcommandParser` reports it through the subcommand that was chosen, with its
usage line, and names the closest option it has. Exit status 2, as every usage error.
:func:`positive_float` and :func:`int_at_least` are argparse value types in the same style.
"""

from __future__ import annotations

import argparse
import difflib


class SubcommandParser(argparse.ArgumentParser):
    """A top-level parser whose subcommands report their own unknown options."""

    def parse_args(self, args=None, namespace=None):  # type: ignore[override]
        parsed, unknown = self.parse_known_args(args, namespace)
        if unknown:
            sub = getattr(parsed, "_subparser", None) or self
            word = next((u for u in unknown if u.startswith("-")), unknown[0]).split("=")[0]
            close = difflib.get_close_matches(word, list(sub._option_string_actions), n=1)
            hint = f" (did you mean {close[0]}?)" if close else ""
            sub.error(f"unrecognized arguments: {' '.join(unknown)}{hint}")
        return parsed

    def add_subparsers(self, **kwargs):
        """As argparse's, but each subcommand remembers its parser for the error above."""
        action = super().add_subparsers(**kwargs)
        add_parser = action.add_parser

        def add_remembered(name, **kw):
            sub = add_parser(name, **kw)
            sub.set_defaults(_subparser=sub)
            return sub

        action.add_parser = add_remembered
        return action


def positive_float(text: str) -> float:
    """An argparse ``type``: a number > 0, else a usage error naming the value."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return value


def int_at_least(low: int):
    """An argparse ``type``: a whole number >= ``low``, else a usage error naming the value."""

    def conv(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"must be >= {low}, got {value}")
        return value

    return conv
