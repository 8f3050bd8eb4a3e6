"""Linear time-invariant systems: frequency responses, -3 dB crossing analysis, zero-order-hold discretization.

The bottom layer of mmtool next to :mod:`mmtool.models` and :mod:`mmtool.io`: it depends
on numpy and scipy only (and :mod:`mmtool.errors`), and every layer above it
(:mod:`mmtool.sysid`, :mod:`mmtool.emulator`, :mod:`mmtool.tuning`, :mod:`mmtool.reports`)
evaluates frequency responses and bandwidths here (docs/tuning.md, section 5).
"""
