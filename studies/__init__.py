"""Research studies: scripts a user does not call from ``biobalance``, run from the
repository's root. Each reproduces the numbers its doc page quotes.

- :mod:`studies.realisations`: the realisations of the controller on the servo robot compared
  in the actuator twin (docs/realisations.md); ``python -m studies.realisations long``
  prints section 4's table.
- ``studies/closing_the_loop.py``: the gain sets on the stand-in robot, as a table and a
  figure (docs/identification.md, "Closing the loop, measured").
- ``studies/closing_the_loop_pty.py``: the same gain sets through the hardware runner against
  the emulator over a pseudo-terminal (docs/identification.md).
- ``studies/calibrate_over_pty.py``: ``biobalance calibrate`` against ``emulate --jig``, typed
  as a user at two terminals would (docs/sim-to-real.md, "Calibrate over the pty first").
"""
