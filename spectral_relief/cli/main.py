"""The ``spectral-relief`` command.

Each sub-command lives in its own module under :mod:`spectral_relief.cli` and
exposes a ``click`` command named ``command``; :mod:`~spectral_relief.cli.registry`
lists them, so adding a sub-command means adding one module and its line there.
Errors become a one-line message on stderr; the exit code is 1 when the command
failed on the data and 2 for bad usage or bad parameters (``EXIT_*`` below);
``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import sys
import warnings

import click

from .. import __version__
from ..errors import ParameterError, SpectralReliefError
from .registry import STEP_COMMANDS, LazyGroup

__all__ = ["main", "cli", "EXIT_OK", "EXIT_FAILED", "EXIT_USAGE", "EXIT_INTERRUPTED"]

#: The exit-code rule (README, "Exit codes"): 0 done; 1 failed on the data
#: (the input cannot be read or processed, a result failed its self-check,
#: not enough memory); 2 bad usage or bad parameters (an unknown option, a
#: value out of range, an unknown output format or a missing output folder:
#: click's usage errors and every ParameterError); 130 interrupted.
EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130


@click.group(cls=LazyGroup, table={**STEP_COMMANDS, "batch": "spectral_relief.cli.batch"},
             context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="spectral-relief")
@click.option("--debug", is_flag=True, help="Show full tracebacks on errors.")
@click.pass_context
def cli(ctx: click.Context, debug: bool) -> None:
    """Turn 3D meshes into high and bas reliefs; spectral mesh processing."""
    ctx.obj = {"debug": debug}


def _debug_requested(argv: list[str]) -> bool:
    """``--debug`` among the group's options, i.e. before the sub-command."""
    for arg in argv:
        if arg == "--debug":
            return True
        if not arg.startswith("-"):
            return False
    return False


def main(argv: list[str] | None = None) -> int:
    """Run the ``spectral-relief`` command line (the console script's entry point).

    Parameters
    ----------
    argv : list of str, optional
        The arguments after the program name; default ``sys.argv[1:]``.

    Returns
    -------
    int
        The exit code: 0, 1 when the command failed on the data
        (``EXIT_*``), 2 for bad usage or parameters, 130 when interrupted.
        Errors are reported on stderr, not raised (except with ``--debug``).
    """
    args = list(sys.argv[1:] if argv is None else argv)
    debug = _debug_requested(args)
    if not debug:
        warnings.showwarning = _show_warning
    try:
        rv = cli.main(args=args, prog_name="spectral-relief", standalone_mode=False)
        if isinstance(rv, int) and not isinstance(rv, bool):
            return rv  # a command's ctx.exit(code) comes back as its return value
    except click.exceptions.Abort:
        click.echo("spectral-relief: interrupted", err=True)
        return 130
    except click.UsageError as exc:
        if debug:
            raise
        click.echo(f"spectral-relief: error: {_one_line(exc.format_message()).rstrip('.')}"
                   f"{_help_hint(exc)}",
                   err=True)
        return EXIT_USAGE
    except click.ClickException as exc:
        if debug:
            raise
        exc.show()
        return exc.exit_code
    except click.exceptions.Exit as exc:
        return exc.exit_code
    except KeyboardInterrupt:
        click.echo("spectral-relief: interrupted", err=True)
        return 130
    except ParameterError as exc:
        if debug:
            raise
        click.echo(f"spectral-relief: error: {_one_line(exc)}", err=True)
        return EXIT_USAGE
    except SpectralReliefError as exc:
        if debug:
            raise
        click.echo(f"spectral-relief: error: {_one_line(exc)}", err=True)
        return EXIT_FAILED
    except MemoryError:
        if debug:
            raise
        click.echo("spectral-relief: error: out of memory; try a smaller mesh "
                   "(clean --decimate) or fewer eigenpairs", err=True)
        return EXIT_FAILED
    except Exception as exc:  # noqa: BLE001 - the last line of defence
        if debug:
            raise
        click.echo(
            f"spectral-relief: internal error: {type(exc).__name__}: {_one_line(exc)} "
            "(run with --debug for the traceback and report it)", err=True)
        return 1
    return 0


def _help_hint(exc: click.UsageError) -> str:
    ctx = getattr(exc, "ctx", None)
    if ctx is None:
        return "; see 'spectral-relief --help'"
    return f"; see '{ctx.command_path} --help'"


def _show_warning(message, category, filename, lineno, file=None, line=None):
    click.echo(f"spectral-relief: warning: {_one_line(message)}", err=True)


def _one_line(exc: BaseException | str) -> str:
    text = " ".join(str(exc).split())
    return text or type(exc).__name__


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
