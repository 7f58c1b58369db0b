"""The ``spectral-relief`` command: the group (``main``) and one module per sub-command.

Each command module exposes a ``click`` command named ``command``;
``registry`` lists them.  ``common`` and ``relief_options`` hold what several
commands share, ``selfcheck`` the checks a result passes before it is
written.  Module-level imports stay light (click and the standard library):
heavy libraries are imported inside the command function, so
``spectral-relief --help`` stays fast.
"""
