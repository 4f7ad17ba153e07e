"""``vision-artic``: the parser and the dispatch to one module per subcommand.

Each subcommand module defines ``add_parser(subparsers)`` (argparse only, no heavy
imports) and ``run(args) -> int`` (unpacks ``args`` and calls one library function).
Known user errors (:class:`VisionArticError`) print one line on stderr and exit 2;
anything else is a bug and keeps its traceback (exit 1).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import logging
import os
import re
import sys
from collections.abc import Iterator

from vision_artic import __version__
from vision_artic.core.params import ParameterError
from vision_artic.errors import VisionArticError, suggest

#: Subcommands in the order of the pipeline; each is vision_artic.cli.<name>.
#: ``RUST_LOG`` of the commands (unless the user sets one): rerun's own lines about a
#: failed .rrd write stay off stderr; the error is reported once, in the project's words.
QUIET_RERUN_LOG = "warn,re_log_encoding=off,re_sdk=off"
SUBCOMMANDS = ["calibrate", "track", "convert", "learn", "process", "evaluate", "inspect",
               "render", "print", "export", "live", "batch"]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="vision-artic",
        description="Learn kinematic models of articulated objects from marker video: "
                    "video -> marker poses -> parts -> link models -> kinematic tree.")
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0,
                        help="more log output (-vv for debug)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in SUBCOMMANDS:
        importlib.import_module(f"vision_artic.cli.{name}").add_parser(sub)
    for p in sub.choices.values():
        mark_required(p)
    return parser


def mark_required(parser: argparse.ArgumentParser) -> None:
    """End the help of each required option with ``(required)`` (argparse lists required
    options under "options" like the optional ones)."""
    for action in parser._actions:
        if action.required and action.option_strings and action.help \
                and "(required" not in action.help:
            action.help = f"{action.help} (required)"


def unknown_command(argv: list[str]) -> str | None:
    """One error line when the first word of ``argv`` that is not an option is not a
    subcommand (with the closest one), else None."""
    word = next((a for a in argv if not a.startswith("-")), None)
    if word is None or word in SUBCOMMANDS:
        return None
    close = suggest(word, SUBCOMMANDS)
    hint = f"did you mean '{close}'? " if close else ""
    return (f"vision-artic: error: unknown command '{word}'; {hint}commands: "
            f"{', '.join(SUBCOMMANDS)}")


def unknown_options(parser: argparse.ArgumentParser, command: str | None,
                    extras: list[str]) -> str:
    """One error line for arguments no option took, with the closest option of the
    subcommand for the first unknown ``--option``."""
    sub = next((a for a in parser._actions if isinstance(a, argparse._SubParsersAction)),
               None)
    target = sub.choices[command] if sub is not None and command in (sub.choices or {}) \
        else parser
    prog = f"vision-artic {command}" if command else "vision-artic"
    options = [o for o in target._option_string_actions if o.startswith("--")]
    hint = ""
    for word in extras:
        if word.startswith("--"):
            close = suggest(word.split("=", 1)[0], options)
            if close:
                hint = f"; did you mean {close}?"
                break
    return (f"{prog}: error: unrecognized arguments: {' '.join(extras)}{hint} "
            f"(see {prog} --help)")


def _options_by_dest(parser: argparse.ArgumentParser, nested: bool) -> dict[str, str]:
    """The long option of each destination of ``parser`` (the first one declared), and
    with ``nested`` of its own subcommands' (``print markers``, ``print board``)."""
    out: dict[str, str] = {}
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            if nested:
                for p in action.choices.values():
                    for dest, flag in _options_by_dest(p, True).items():
                        out.setdefault(dest, flag)
        elif action.option_strings:
            out.setdefault(action.dest, max(action.option_strings, key=len))
    return out


def parameter_line(parser: argparse.ArgumentParser, command: str | None,
                   exc: ParameterError) -> str:
    """The error line of a setting outside its constraints, naming the subcommand's
    option whose destination is the setting's field (else the library's own words).
    An error that names other settings (``requirement_with``) gets their options too."""
    sub = next((a for a in parser._actions if isinstance(a, argparse._SubParsersAction)),
               None)
    target = sub.choices.get(command, parser) if sub is not None else parser
    flags = _options_by_dest(target, nested=target is not parser)
    if exc.field not in flags:
        return str(exc)
    with_flags = getattr(exc, "requirement_with", None)
    requirement = (exc.requirement if with_flags is None
                   else with_flags(lambda field: flags.get(field, field)))
    return f"{flags[exc.field]} {requirement}"


#: Setting names (and phrases) the library's messages use, and the option that sets each (used when
#: the subcommand has it).
SETTING_OPTIONS = {"static_camera": "--static-camera", "marker_size_m": "--marker-size",
                   "stall_timeout_s": "--stall-timeout",
                   "topics applies": "--topics applies"}


def option_words(parser: argparse.ArgumentParser, command: str | None, text: str) -> str:
    """``text`` with each setting name of :data:`SETTING_OPTIONS` replaced by the option
    of ``command`` that sets it."""
    sub = next((a for a in parser._actions if isinstance(a, argparse._SubParsersAction)),
               None)
    target = sub.choices.get(command, parser) if sub is not None else parser
    for name, flag in SETTING_OPTIONS.items():
        if name in text and flag.split()[0] in target._option_string_actions:
            text = re.sub(rf"(?<![\w.-]){name}(?![\w-])", flag, text)
    return text


@contextlib.contextmanager
def _warnings_in_option_words(parser: argparse.ArgumentParser, command: str | None
                              ) -> Iterator[None]:
    """Log records made inside the block speak the CLI's words (setting names become
    the options that set them)."""
    make = logging.getLogRecordFactory()

    def factory(*args, **kwargs) -> logging.LogRecord:
        record = make(*args, **kwargs)
        if record.levelno >= logging.WARNING:
            record.msg, record.args = option_words(parser, command, record.getMessage()), ()
        return record

    logging.setLogRecordFactory(factory)
    try:
        yield
    finally:
        logging.setLogRecordFactory(make)


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; returns the exit status (0 ok, 2 bad input, 1 internal error)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    os.environ.setdefault("RUST_LOG", QUIET_RERUN_LOG)  # read once, as rerun loads
    bad = unknown_command(argv)
    if bad is not None:
        print(bad, file=sys.stderr)
        return 2
    parser = build_parser()
    try:
        args, extras = parser.parse_known_args(argv)
        if extras:
            print(unknown_options(parser, args.command, extras), file=sys.stderr)
            return 2
    except SystemExit as exc:  # argparse exits 2 on usage errors, 0 on --help
        return int(exc.code or 0)
    if args.command is None:
        parser.print_help(sys.stderr)
        return 2
    level = [logging.WARNING, logging.INFO, logging.DEBUG][min(args.verbose, 2)]
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    module = importlib.import_module(f"vision_artic.cli.{args.command}")
    try:
        with _warnings_in_option_words(parser, args.command):
            return int(module.run(args) or 0)
    except ParameterError as exc:
        print(f"vision-artic {args.command}: error: {parameter_line(parser, args.command, exc)}",
              file=sys.stderr)
        return 2
    except VisionArticError as exc:
        print(f"vision-artic {args.command}: error: "
              f"{option_words(parser, args.command, str(exc))}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"vision-artic {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into e.g. `head`: not an error
        with contextlib.suppress(OSError):
            sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - silence the final flush
        return 0


def entry_point() -> None:
    """Console-script entry point."""
    sys.exit(main())
