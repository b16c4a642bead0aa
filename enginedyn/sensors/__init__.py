"""Crank-wheel sensors: wheels, synthetic traces and raw recordings, and decoding raw recordings into speed traces.

:mod:`.wheel` wheels; :mod:`.trace` synthetic speed traces of a steady orbit or a transient; :mod:`.edges` edges
of a sampled channel; :mod:`.raw_io` reading raw recordings; :mod:`.decode` edges to a speed
trace; :mod:`.synthetic` raw recordings as a sensor and DAQ give them (docs/decode.md).
"""

from .trace import DEFAULT_NOISE_REL, DEFAULT_TOOTH_ERROR_DEG, synthetic_trace, transient_trace
from .wheel import CrankWheel

__all__ = ["DEFAULT_NOISE_REL", "DEFAULT_TOOTH_ERROR_DEG", "CrankWheel", "synthetic_trace", "transient_trace"]
