"""What the four commands (ppo-train, ppo-eval, ppo-plot, ppo-summary) share: one way to be
called and one way to fail.

Each command is ``main(argv=None)`` (``sys.argv[1:]`` when None), so tests and scripts call it
in-process. Bad input is one line ``<command>: error: <message>`` on stderr and exit code 2,
before anything is written; a failure once work began (an env that raised) is one line and
exit code 1.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from typing import NoReturn

from ppo_cli.errors import ConfigError

EXIT_FAILED = 1  # work began and failed: see the message (and the run dir's log)
EXIT_BAD_INPUT = 2  # bad input: nothing was done


class CommandFailed(SystemExit):
    """A command's one-line error, already printed; carries the line (a sweep job records it
    in its status.json)."""

    def __init__(self, code: int, message: str):
        super().__init__(code)
        self.message = message


def first_line(e: BaseException) -> str:
    """An exception's message up to its first line break."""
    return (str(e).strip().splitlines() or [""])[0]


def error_line(e: BaseException) -> str:
    """The one line of a failure once work began: a RunError's own message, else the
    exception's type and first line."""
    from ppo_cli.errors import RunError

    return first_line(e) if isinstance(e, RunError) else f"{type(e).__name__}: {first_line(e)}"


def fail(prog: str, message: str, code: int = EXIT_BAD_INPUT) -> NoReturn:
    """Print ``prog: error: message`` and exit with ``code``."""
    print(f"{prog}: error: {message}", file=sys.stderr)
    raise CommandFailed(code, message)


def argv_of(argv: Sequence[str] | None) -> list[str]:
    return list(sys.argv[1:] if argv is None else argv)


def run_command(prog: str, body: Callable[[list[str]], None], argv: Sequence[str] | None
                ) -> None:
    """``body(argv)``: a ConfigError is bad input (exit 2), any other exception a failure
    (exit 1), each as one line."""
    from ppo_cli.interrupts import Abort, Interrupted, exit_code, signal_name

    try:
        body(argv_of(argv))
    except ConfigError as e:
        fail(prog, str(e))
    except (Interrupted, Abort) as e:
        print(f"{prog}: stopped ({signal_name(e.signum)}); nothing partial was written",
              file=sys.stderr)
        raise SystemExit(e.exit_code) from None
    except KeyboardInterrupt:
        print(f"{prog}: stopped (SIGINT)", file=sys.stderr)
        raise SystemExit(exit_code(2)) from None
    except Exception as e:
        fail(prog, f"{type(e).__name__}: {first_line(e)}", EXIT_FAILED)
