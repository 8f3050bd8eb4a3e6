"""mmtool: identification and fixed-structure H-infinity tuning of macro-micro manipulators.

The Python API (``docs/api.md``): every name of :data:`__all__` is one of the pipeline's
functions or result types, e.g. ::

    import mmtool
    plant = mmtool.default_plant()                      # or mmtool.load_plant("plant.json")
    r = mmtool.tune(plant, arch="rb", axis="x")         # a frozen TuneResult
    loop = r.to_control(plant)                          # python-control StateSpace, F_des -> F ...

The names are loaded on first use (PEP 562 module ``__getattr__``), so ``import mmtool``
imports nothing heavy and the layer order below is kept: this file maps names to the
modules that define them and imports none of them itself.

Layers (imports flow one way)::

    cli -> pipeline -> reports -> tuning / emulator -> sysid / export -> contract
        -> architectures, bag -> lti, models, io -> errors, progress

(enforced by ``tests/test_layers.py``).

SI units everywhere inside; frequencies in Hz only in names ending ``_hz``.
"""

from __future__ import annotations

__version__ = "0.1.0"

#: Public name -> (module relative to the package, attribute).  ``docs/api.md`` documents them.
_API: dict[str, tuple[str, str]] = {
    # models and files
    "LowPass2": ("models", "LowPass2"),
    "Flexure": ("models", "Flexure"),
    "Environment": ("models", "Environment"),
    "RobotInterface": ("models", "RobotInterface"),
    "AxisPlant": ("models", "AxisPlant"),
    "Plant": ("models", "Plant"),
    "default_plant": ("models", "default_plant"),
    "load_plant": ("contract", "load_plant"),
    "save_plant": ("contract", "save_plant"),
    "read_identify_fit": ("contract", "read_identify_fit"),
    "read_identify_results": ("contract", "read_identify_results"),
    "read_tune": ("contract", "read_tune"),
    "read_gains": ("contract", "read_gains"),
    "load_signals": ("io", "load_signals"),
    "load_bag_signals": ("bag", "load_bag_signals"),
    # identification
    "Experiment": ("sysid.experiment", "Experiment"),
    "chirp": ("sysid.excitation", "chirp"),
    "identify_lowpass2": ("sysid.lowpass2", "identify_lowpass2"),
    "identify_flexure": ("sysid.flexure", "identify_flexure"),
    "identify_stiffness": ("sysid.stiffness", "identify_stiffness"),
    "read_manifest": ("sysid.manifest", "read_manifest"),
    "identify_manifest": ("sysid.manifest", "identify_manifest"),
    # architectures and tuning
    "architecture": ("architectures.registry", "get"),
    "discretize": ("architectures.discrete", "discretize"),
    "tune": ("tuning.tune", "tune"),
    "tune_axes": ("tuning.tune", "tune_axes"),
    "contact_states": ("tuning.contact", "contact_states"),
    "certify": ("tuning.contact", "certify"),
    "closed_loop": ("tuning.loops", "closed_loop"),
    "physical_plant": ("tuning.plant", "physical_plant"),
    "hinfstruct": ("tuning.hinfstruct", "hinfstruct"),
    "load_sof_problems": ("tuning.compleib", "load_sof_problems"),
    # export to a real-time target, MATLAB
    "export_controller": ("export.controller", "export_controller"),
    "write_export": ("export.controller", "write_export"),
    "write_mat": ("export.mat", "write_mat"),
    # emulator, experiments, report, the whole pipeline
    "AxisEmulator": ("emulator.plant", "AxisEmulator"),
    "make_controller": ("emulator.controllers", "make_controller"),
    "run_experiments": ("emulator.experiments.runner", "run_experiments"),
    "bandwidth_experiment": ("emulator.experiments.bandwidth", "bandwidth_experiment"),
    "collision_experiment": ("emulator.experiments.collision", "collision_experiment"),
    "trajectory_experiment": ("emulator.experiments.trajectory", "trajectory_experiment"),
    "peg_in_hole_experiment": ("emulator.experiments.assembly", "peg_in_hole_experiment"),
    "gear_experiment": ("emulator.experiments.assembly", "gear_experiment"),
    "board_experiment": ("emulator.experiments.assembly", "board_experiment"),
    "build_report": ("reports.pdf", "build_report"),
    "run_pipeline": ("pipeline", "run_pipeline"),
    # studies (the study extra: dask, distributed, pyarrow)
    "read_study": ("study.spec", "read_study"),
    "run_study": ("study.execute", "run_study"),
    "read_study_table": ("study.execute", "read_table"),
    # errors
    "MMToolError": ("errors", "MMToolError"),
    "DataError": ("errors", "DataError"),
    "PlantError": ("errors", "PlantError"),
    "OptionError": ("errors", "OptionError"),
    "ConvergenceError": ("errors", "ConvergenceError"),
}

__all__ = sorted(_API)


def __getattr__(name: str):
    """Load a public name on first use (PEP 562) and keep it in the module."""
    try:
        module, attr = _API[name]
    except KeyError:
        raise AttributeError(f"module 'mmtool' has no attribute {name!r}") from None
    import importlib

    value = getattr(importlib.import_module(f".{module}", __name__), attr)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
