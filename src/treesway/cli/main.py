"""The ``treesway`` command: parse, build parameters, call the library.

Each command is its own module of this package (``info``, ``simulate``,
``render``, ``view``, ``analyze``, ``export``) with ``add_parser(subparsers)``
and the function that runs it; they share :mod:`treesway.cli.options` (the
flags every command takes) and :mod:`treesway.cli.budget` (the cost estimate).
Parsing loads no GL, plots or glTF: a command imports them when it runs.
argparse lives here only; nothing below the command line imports it.
"""

from __future__ import annotations

import argparse
import importlib
import re
import sys
from collections.abc import Sequence

from treesway.validate import ParameterError, SimulationError, printable
from treesway.version import __version__

EXIT_SIMULATION_FAILED = 3

COMMANDS = ("info", "simulate", "render", "view", "analyze", "export")
"""The subcommands, in ``--help`` order: each a module ``treesway.cli.NAME``."""


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line, like every other bad input:
    ``treesway CMD: error: ...`` (the usage is one ``--help`` away), exit 2."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        # a negative number in any notation is a value, not an option: argparse's own pattern knows
        # -45 and -0.5 only, and read --wind-dir -1e9 as an option ("expected one argument")
        self._negative_number_matcher = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|infinity|nan)$",
                                                   re.IGNORECASE)

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="treesway", description="Trees swaying in wind, with aerodynamic branch motion.")
    parser.add_argument("--version", action="version", version=f"treesway {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    for command in COMMANDS:
        importlib.import_module(f"treesway.cli.{command}").add_parser(sub)
    return parser


def _command(argv: Sequence[str] | None) -> str:
    """The command named in ``argv`` (``sys.argv[1:]`` when None), for a
    message before the arguments are parsed: the first word that is not an
    option, if it is a command; else ''."""
    words = sys.argv[1:] if argv is None else list(argv)
    first = next((w for w in words if not str(w).startswith("-")), "")
    return first if first in COMMANDS else ""


def _parser_of(parser: argparse.ArgumentParser, command: str | None) -> argparse.ArgumentParser:
    """The parser of ``command`` (``parser`` itself when there is none)."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction) and command in action.choices:
            return action.choices[command]
    return parser


def _flag_hint(parser: argparse.ArgumentParser, extra: Sequence[str]) -> str:
    """`` (did you mean '--wind-speed'?)`` for the first misspelt flag of
    ``extra`` that is close to one of ``parser``'s, else ``""``."""
    from treesway.validate import close_hint

    flags = [f for f in parser._option_string_actions if f.startswith("--")]
    for word in extra:
        if str(word).startswith("--"):
            hint = close_hint(str(word).split("=", 1)[0], flags)
            if hint:
                return hint
    return ""


def _run(argv: Sequence[str] | None, ran: list[str]) -> int:
    """Parse and run one command; every error that is not a signal becomes
    its one line and exit status. ``ran`` receives the command's name."""
    try:
        parser = build_parser()
        args, extra = parser.parse_known_args(argv)
        if extra:  # the command's own parser says so: treesway CMD: error: unrecognized arguments: ...
            own = _parser_of(parser, getattr(args, "command", None))
            own.error(f"unrecognized arguments: {' '.join(extra)}{_flag_hint(own, extra)}")
        if not getattr(args, "func", None):
            parser.print_help()
            return 2
        ran.append(args.command)
        from treesway.progress import command_notes

        command_notes(args.command, quiet=getattr(args, "quiet", False))
        try:
            return int(args.func(args) or 0)
        finally:
            command_notes()
    except ParameterError as e:  # a name from a file or the command line in it: its control characters escaped
        print(f"treesway {ran[-1]}: error: {printable(e)}", file=sys.stderr)
        return 2
    except SimulationError as e:  # the state went non-finite: one line, not a traceback
        print(f"treesway {ran[-1]}: error: {printable(e)}", file=sys.stderr)
        return EXIT_SIMULATION_FAILED
    except BrokenPipeError:  # output piped into `head` and the like
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as e:  # a file system problem no check caught: still one line
        print(printable(f"treesway {ran[-1]}: error: {e.strerror or e}"
                        f"{': ' + str(e.filename) if getattr(e, 'filename', None) else ''}"), file=sys.stderr)
        return 2
    except Exception as e:
        # a signal that arrived inside a C callback comes back wrapped (numba's
        # unpickler while it loads a kernel: a SystemError "returned a result
        # with an exception set" caused by the KeyboardInterrupt): unwrap it
        from treesway.signals import wrapped_interrupt

        interrupt = wrapped_interrupt(e)
        if interrupt is None:
            raise
        raise interrupt from None


def main(argv: Sequence[str] | None = None) -> int:
    """The ``treesway`` command. SIGINT, SIGTERM and SIGHUP are handled from
    the first instant -- before the commands, numpy and numba are imported
    (``import treesway`` loads nothing heavy) -- so a signal at any moment
    is one line, ``treesway CMD: interrupted`` (exit 130) or ``terminated``
    (128 + the signal).

    ``main()`` with no arguments is the program (it reads ``sys.argv``, as
    the ``treesway`` script and ``python -m treesway.cli`` call it): its
    handlers stay until the process exits, so a signal after the command is
    done -- while the interpreter shuts down -- is the same one line, never
    a death by the signal (:func:`treesway.signals.settle`). ``main(argv)``
    puts the caller's handlers back when it returns."""
    from treesway.fileio import made_folders_mark, remove_made_folders
    from treesway.signals import exit_status, handle_signals, line, settle

    program = argv is None
    ran = [_command(argv)]
    with handle_signals(keep=program):  # SIGTERM and SIGHUP clean up like Ctrl-C
        mark = made_folders_mark()
        try:
            try:
                status = _run(argv, ran)
            finally:
                remove_made_folders(mark)  # the output folders this command made for nothing (refused, failed)
            if program:  # a signal from here on ends the process with its line
                settle(status, ran[-1], said=False)
        except KeyboardInterrupt as e:  # while this runs, a second signal is only recorded
            sys.stderr.write(line(ran[-1], e))
            sys.stderr.flush()
            status = exit_status(e)
            if program:
                settle(status, ran[-1], said=True)
    return status
