"""The ``simcars`` command line: generate synthetic recordings, extract convoy scenes, analyse them, evaluate,
render videos, write offline RL datasets.

Every command reports bad input as one ``simcars: error: ...`` line naming the file, column or option, and
exits with status 2; nothing already written is lost (outputs are written atomically, existing files are replaced
only with ``--force``, an output folder is checked writable before any work). Ctrl-C or SIGTERM prints one line
and exits with status 130. Output is written in the console's encoding whatever it is (characters it lacks,
e.g. λ or →, are escaped).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import logging
import signal
import sys
import threading

from simcars.replay import SimCARSError

from . import analyse, bench, benchmark, dataset, evaluate, generate, render, scenes

#: Exit status after Ctrl-C or SIGTERM (128 + SIGINT, as a shell reports it).
INTERRUPTED = 130


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="simcars", description="SimCARS: causal analysis of recorded traffic.")
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress details")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for command in (generate, scenes, bench, benchmark, analyse, evaluate, render, dataset):
        command.add_parser(commands)
    return parser


def main(argv: list[str] | None = None) -> int:
    _tolerant_console()
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, format="%(levelname)s %(message)s")
    try:
        with _sigterm_as_interrupt():
            return args.run(args)
    except SimCARSError as error:
        print(f"simcars: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("simcars: interrupted; finished outputs are kept (a rerun resumes)", file=sys.stderr)
        return INTERRUPTED


def _tolerant_console() -> None:
    """Let stdout and stderr write any text whatever their encoding (a C locale, a cp1252 console or redirect):
    characters the encoding lacks are written as backslash escapes instead of raising UnicodeEncodeError."""
    for stream in (sys.stdout, sys.stderr):
        if isinstance(stream, io.TextIOWrapper):
            stream.reconfigure(errors="backslashreplace")


@contextlib.contextmanager
def _sigterm_as_interrupt():
    """While in the ``with`` body (in the main thread), SIGTERM raises KeyboardInterrupt, as Ctrl-C does: the
    run stops the same way (workers ended, finished outputs kept)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(signum, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
