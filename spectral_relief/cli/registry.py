"""The sub-commands of ``spectral-relief``, by name, and the click group that loads them.

Each command lives in its own module of this package and exposes a ``click``
command named ``command``; its module is imported only when the command is
listed or run, so ``spectral-relief --help`` stays fast.  The tables name
modules by their full dotted path (the layer test in ``tests/test_layers.py``
reads such strings as imports).

:data:`STEP_COMMANDS` are the commands a batch step may run; ``batch`` itself
sits above the batch package and is added by :mod:`spectral_relief.cli.main`.
"""

from __future__ import annotations

import importlib

import click

__all__ = ["STEP_COMMANDS", "LazyGroup", "load_command", "steps_group"]

STEP_COMMANDS: dict[str, str] = {
    "basrelief": "spectral_relief.cli.basrelief",
    "clean": "spectral_relief.cli.clean",
    "compress": "spectral_relief.cli.compress",
    "decompress": "spectral_relief.cli.decompress",
    "eigen": "spectral_relief.cli.eigen",
    "info": "spectral_relief.cli.info",
    "relief": "spectral_relief.cli.relief",
    "render": "spectral_relief.cli.render",
    "smooth": "spectral_relief.cli.smooth",
    "tune": "spectral_relief.cli.tune",
    "view": "spectral_relief.cli.view",
}


def load_command(module: str) -> click.Command:
    """Import a command module and return its ``command``.

    Parameters
    ----------
    module : str
        The module's full dotted name, e.g. ``"spectral_relief.cli.clean"``.

    Returns
    -------
    click.Command
    """
    return importlib.import_module(module).command


class LazyGroup(click.Group):
    """A click group whose sub-commands are imported on first use.

    Parameters
    ----------
    *args, **kwargs
        As for :class:`click.Group`.
    table : dict of str to str
        Command name to the full dotted name of its module.
    """

    def __init__(self, *args, table: dict[str, str], **kwargs):
        super().__init__(*args, **kwargs)
        self.table = dict(table)

    def list_commands(self, ctx: click.Context) -> list[str]:
        """List the sub-command names, sorted, without importing them.

        Parameters
        ----------
        ctx : click.Context
            The current context (unused).

        Returns
        -------
        list of str
        """
        return sorted(self.table)

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        """Import and return the sub-command ``cmd_name``.

        Parameters
        ----------
        ctx : click.Context
            The current context (unused).
        cmd_name : str
            A name of the group's table.

        Returns
        -------
        click.Command or None
            None when the name is not in the table (click then reports it).
        """
        module = self.table.get(cmd_name)
        return None if module is None else load_command(module)


def steps_group() -> LazyGroup:
    """Build a group of the batch step commands only (what a batch worker runs).

    Returns
    -------
    LazyGroup
    """
    return LazyGroup("spectral-relief", table=STEP_COMMANDS,
                     context_settings={"help_option_names": ["-h", "--help"]})
