"""The paper's closed-loop experiments on the emulator, and the overall comparison table.

Every experiment takes one axis plant (:class:`mmtool.models.AxisPlant`), an
architecture (``"unified"`` | ``"lf"`` | ``"rb"``) and its gains dict (the
contract keys of :mod:`mmtool.architectures`), runs the
paper's procedure with one sensor-noise seed per repetition and returns a
frozen result with ``to_dict()``.  The metric definitions are in ``docs/experiments.md``.

Modules (import from them directly; this package re-exports nothing):

- :mod:`.common` -- emulator options (``DEFAULT_CONFIG``), ``MetricSettings``, ``Summary``,
  noise seeds, the in-contact start state, the guarded run, decimated traces.
- :mod:`.bandwidth` -- chirp in contact, reduced-order fit, -3 dB cutoff, H1 FRF.
- :mod:`.collision` -- collision with a surface ``gap`` away, ``F_des = 20 N`` from ``t = 0``.
- :mod:`.trajectory` -- ``F_des`` 10 N <-> 20 N with quintic transitions, in contact.
- :mod:`.assembly` -- the assembly tasks peg-in-hole, gear and board on the three-axis
  emulator (:mod:`mmtool.emulator.assembly`): spiral search under 0 N lateral force control;
  the lateral force RMS after engagement.
- :mod:`.free_air` -- mmtool's free-air hold and centring step (no contact, ``F_des = 0``):
  end stops, drift, time into the band, on every axis.
- :mod:`.comparison` -- the paper's table (values, relative improvements, ``PAPER``, CSV).
- :mod:`.runner` -- ``run_experiments`` over experiments and architectures, ``EXPERIMENTS``,
  ``PAPER_RUNS``.
"""
