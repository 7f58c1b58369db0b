"""The bas relief of Weyrich et al. 2007: gradient-domain compression of a depth map.

``pipeline`` takes a scene (or a depth map) to a compressed height field;
``poisson`` is its grid Poisson solver (multigrid-preconditioned CG, or a DCT
solve when the mask covers the whole image).
"""

from .params import BasReliefParams, BasReliefResult
from .pipeline import bas_relief, bas_relief_from_depth

__all__ = ["BasReliefParams", "BasReliefResult", "bas_relief", "bas_relief_from_depth"]
