"""Controllers and results for other tools: a real-time target, MATLAB/Simulink, C.

Modules:

- :mod:`.controller`: :func:`export_controller`, the discretized controller of every axis
  of a tune (or gains) JSON at one sample rate, as JSON, CSV, ``.mat`` or C;
- :mod:`.c_code`: the C header and source of an export (one struct per block, an init and
  a step function, double precision, no allocation, no dependencies);
- :mod:`.mat`: any JSON document of mmtool as a MATLAB ``.mat`` file (``--mat``).

The discretization itself is :func:`mmtool.architectures.discrete.discretize` (its one
home); see ``docs/contract.md`` (``mmtool export``) and ``docs/architectures.md``.

Layer: above :mod:`mmtool.contract` (it reads tune JSONs) and :mod:`mmtool.architectures`,
beside :mod:`mmtool.sysid`; only the CLI and the package's API import it.
"""
