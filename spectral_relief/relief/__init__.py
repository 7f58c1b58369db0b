"""The high relief (DESIGN.md 4): one session, stages as functions, pluggable solvers.

:func:`high_relief` runs the whole pipeline once; :class:`ReliefSession`
prepares the scene (frame, perspective, visibility, parts, the solver's
factorisation or basis) for many solves:

1. the relief frame (``scene``), forced perspective (``perspective``),
   visibility (``attenuation``), parts;
2. attenuation points by k-means, their migration, one constraint per part,
   pseudo-edges between parts (``constraints``, ``parts``);
3. the reconstruction from differential coordinates (``solvers``:
   ``exact``, ``direct``; ``spectral_solver``);
4. re-seat, physical size, depth budget (``depth_budget``), the cut at the
   plane and the solid (``finish``); metrics (``report``, ``quality``).
"""

from ..geometry.autoview import auto_view
from .finish import ReliefResult
from .params import SESSION_FIELDS, ReliefParams
from .scene import relief_frame
from .session import ReliefSession, high_relief

__all__ = ["ReliefParams", "ReliefResult", "ReliefSession", "high_relief", "relief_frame",
           "auto_view", "SESSION_FIELDS"]
