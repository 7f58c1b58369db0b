"""Sub-commands of ``spectral-relief``: one module each, exposing ``command``.

Modules whose name starts with ``_`` hold shared helpers and are not
sub-commands.  Keep module-level imports light (click and the standard
library): heavy libraries are imported inside the command function, so
``spectral-relief --help`` stays fast.
"""
