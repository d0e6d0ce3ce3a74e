"""Software-in-the-loop: the firmware core built for the host, closed around the dynamics model.

* :mod:`.core` loads the exact C of the UNO (core + generated headers) as a shared library;
* :mod:`.engines` puts a controller behind one interface: ``sil`` (that library, fed through
  the real frame parser), ``float`` (the Python float design) and ``pil`` (the AVR image in
  simavr, :mod:`mamr_host.pil`);
* :mod:`.closed_loop` runs a :class:`~mamr_host.scenarios.Scenario` in lockstep.
"""
