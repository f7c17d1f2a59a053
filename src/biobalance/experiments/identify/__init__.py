"""Sim-to-real identification (docs/sim-to-real.md): deviations, replay, fit, report.

Submodules: :mod:`.deviation` (what differs, the prior ranges, the file), :mod:`.replay`
(logged pulses through the physics), :mod:`.kernel` (its compiled loop), :mod:`.fit`
(bounded least squares, intervals), :mod:`.report` (the outputs).
"""

__all__: list[str] = []
