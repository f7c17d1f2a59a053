"""On the robot: the hardware description, the servo controllers and the hardware loop.

Device side (what the robot *is*; no port is opened, the simulated twin uses these):

- :mod:`.config`    the hardware TOML file (boards, servos, springs, joint geometry,
  potentiometers), validated; :func:`~biobalance.hardware.config.load_hardware`
- :mod:`.spring`    the series elastic element of Fig. 6
- :mod:`.pipeline`  joint torques -> servo pulses and protocol values (Fig. 5), and the
  inverse pieces an emulator needs
- :mod:`.bus`       :class:`~biobalance.hardware.bus.ServoBus`, the interface every servo
  controller driver implements, and the limit-keeping functions they share
- :mod:`.pololu`    the Pololu controllers, one module each (:mod:`.pololu.maestro`,
  :mod:`.pololu.ssc`; :mod:`.pololu.wire` what both speak, the Mini SSC command included):
  constants, encoders, decoders, drivers
- :mod:`.boards`    a file's ``[[boards]]`` -> the vendor's bus, decoder, servo numbering and
  pulse resolution
- :mod:`.budget`    the serial budget (bytes per update against the baud rate)
- :mod:`.sensors`   potentiometer calibration and velocity estimation

Loop side (running on a real or emulated robot):

- :mod:`.link`      glue: open the port, the servos on their bus, potentiometer readers
- :mod:`.runner`    the fixed-rate loop with its safe stops; :mod:`.run_options` what a run
  is given and gives back, :mod:`.run_log` its log
- :mod:`.emulator`  a robot behind a pseudo-terminal that speaks the boards' protocol

The commands are in :mod:`biobalance.cli.hardware` (``run``, ``calibrate``),
:mod:`biobalance.cli.emulate` (``emulate``) and
:mod:`biobalance.cli.pipeline` (``pipeline``). Submodules are imported on demand (``from
biobalance.hardware import pipeline``), so that importing this package does not pull in numpy,
pydantic or typer by itself.
"""

__all__: list[str] = []  # nothing is imported here; see the submodules above
