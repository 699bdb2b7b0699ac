"""The command-line reference (``docs/cli.md``), written from ``mm-pin``'s own argument parser.

Every subcommand gets a section with its summary and a table of its options: the option strings,
the argument (``metavar``, choices or ``nargs``), the default and the help text, each as the parser
holds it. ``tests/test_cli.py`` checks that the committed reference is what this module writes for
the parser of the moment, so an option, default or help changed in the code and not in the docs is
a failing test. The text is built from the parser's actions, not from argparse's formatted
``--help`` (whose layout depends on the Python version and the terminal's width).

``python -m mm_pin.clidoc docs/cli.md`` rewrites the file (atomically).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

__all__ = ["reference", "main"]

_HEADER = """# Command-line reference

Every subcommand of `mm-pin` and each of its options, as `mm-pin SUBCOMMAND --help` gives them
(with the argument each option takes and its default). Written by `python -m mm_pin.clidoc
docs/cli.md` from the parser itself; `tests/test_cli.py` checks that this file is what the parser
says. The guides explain the options by topic: [robots](robots.md), [limits](limits.md),
[observer](observer.md), [sweeps](sweeps.md), [replay](replay.md), [MuJoCo](mujoco.md),
[speed](speed.md); [errors](errors.md) lists the exit codes and messages.
"""


def _cell(text: object) -> str:
    """A Markdown table cell: pipes escaped, the text on one line."""
    return " ".join(str(text).split()).replace("|", "\\|")


def _expanded(help_text: str, action: argparse.Action, prog: str) -> str:
    """The help with argparse's ``%(default)s``-style fields filled in, as ``--help`` prints it."""
    if "%" not in help_text:
        return help_text
    fields = {k: v for k, v in vars(action).items() if v is not argparse.SUPPRESS}
    for name, value in list(fields.items()):
        if hasattr(value, "__name__"):
            fields[name] = value.__name__
    fields["prog"] = prog
    if fields.get("choices") is not None:
        fields["choices"] = ", ".join(map(str, fields["choices"]))
    return help_text % fields


def _argument(action: argparse.Action) -> str:
    """What the option takes: nothing for a flag, else its metavar (or choices), with its repetition."""
    if action.nargs == 0:
        return ""
    if action.metavar is not None:
        names = action.metavar if isinstance(action.metavar, tuple) else (action.metavar,)
    elif action.choices is not None:
        names = ("{" + ",".join(map(str, action.choices)) + "}",)
    else:
        names = (action.dest.upper(),)
    kind = {float: " (number)", int: " (integer)"}.get(action.type, "")  # type: ignore[call-overload]
    return _repeated(names, action.nargs) + kind


def _repeated(names: tuple[str, ...], nargs: object) -> str:
    """The metavar(s) as argparse's usage line repeats them for ``nargs``."""
    if nargs is None:
        return names[0]
    if nargs == "?":
        return f"[{names[0]}]"
    if nargs == "*":
        return f"[{names[0]} ...]"
    if nargs == "+":
        return f"{names[0]} [{names[0]} ...]"
    if isinstance(nargs, int):
        return " ".join(names if len(names) == nargs else names * nargs)
    return str(nargs)


def _default(action: argparse.Action) -> str:
    """The default, as the parser stores it ("required" for a required option, empty for a flag's ``False``)."""
    if action.required:
        return "required"
    if action.default is argparse.SUPPRESS:
        return ""
    if action.nargs == 0 and action.default in (False, None):
        return ""
    if action.default is None:
        return ""
    if isinstance(action.default, (list, tuple)):
        return " ".join(map(str, action.default)) if action.default else "(none)"
    return str(action.default)


def _shown_default(action: argparse.Action) -> str:
    """The default column: the value in code type, "*required*", or empty."""
    default = _default(action)
    if default == "required" and action.required:
        return "*required*"
    return f"`{_cell(default)}`" if default else ""


def _rows(parser: argparse.ArgumentParser) -> list[str]:
    """The option tables of one parser, one table per argument group that has options."""
    lines: list[str] = []
    for group in parser._action_groups:
        actions = [a for a in group._group_actions
                   if not isinstance(a, (argparse._HelpAction, argparse._SubParsersAction))]
        if not actions:
            continue
        title = group.title or "arguments"
        lines += ["", f"**{title}**", "", "| option | argument | default | help |", "|---|---|---|---|"]
        for action in actions:
            name = ", ".join(f"`{s}`" for s in action.option_strings) or f"`{action.dest}` (positional)"
            argument = _argument(action)
            lines.append("| " + " | ".join((
                name,
                f"`{_cell(argument)}`" if argument else "",
                _shown_default(action),
                _cell(_expanded(action.help or "", action, parser.prog)),
            )) + " |")
    return lines


def reference(parser: argparse.ArgumentParser | None = None) -> str:
    """The Markdown reference of ``parser`` (``mm-pin``'s, :func:`mm_pin.cli.build_parser`, by default)."""
    if parser is None:
        from .cli import build_parser

        parser = build_parser()
    subparsers = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    lines = [_HEADER.rstrip("\n"), "", f"`{parser.prog}`: {parser.description}"]
    if not subparsers:
        lines += _rows(parser)
        return "\n".join(lines) + "\n"
    summaries = {choice.dest: choice.help for choice in subparsers[0]._choices_actions}
    lines += ["", "| subcommand | what it does |", "|---|---|"]
    lines += [f"| [`{name}`](#{parser.prog}-{name}) | {_cell(summaries.get(name, ''))} |"
              for name in subparsers[0].choices]
    for name, sub in subparsers[0].choices.items():
        lines += ["", f"## {parser.prog} {name}", "", _cell(sub.description or summaries.get(name, ""))]
        lines += _rows(sub)
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m mm_pin.clidoc FILE``: write the reference to FILE (``-``: standard output)."""
    from .io import atomic_write_text

    args = list(sys.argv[1:] if argv is None else argv)
    if len(args) != 1:
        print("usage: python -m mm_pin.clidoc FILE  (FILE '-' for standard output)", file=sys.stderr)
        return 2
    text = reference()
    if args[0] == "-":
        sys.stdout.write(text)
    else:
        atomic_write_text(Path(args[0]), text)
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
