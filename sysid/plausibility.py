"""Plausibility rules of the estimators: sample magnitudes, units off by 1000, finite estimates.

Units off by 1000 (a time column in ms, velocities in mm/s, positions in mm, k_env in N/mm)
are caught by plausibility rules that add a warning to ``IdentResult.warnings`` (printed by
the CLI, collected per dataset by the manifest) and never change the estimate:
sample period > :data:`PLAUSIBLE_DT_MAX` (lowpass2, flexure), lowpass2 velocities above
:data:`PLAUSIBLE_VELOCITY_MAX`, a flexure mass outside :data:`PLAUSIBLE_MASS`, a stiffness
record whose contact position spans more than :data:`PLAUSIBLE_CONTACT_SPAN_MAX`.  Samples
beyond :data:`MAX_ABS_SAMPLE` (no unit makes them a measurement) raise :class:`DataError`,
and an SRIVC estimate with non-finite parameters raises :class:`ConvergenceError`.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from ..errors import ConvergenceError, DataError
from .arguments import _name
from .experiment import Experiment

__all__ = ["MAX_ABS_SAMPLE", "PLAUSIBLE_DT_MAX", "PLAUSIBLE_VELOCITY_MAX", "PLAUSIBLE_MASS",
           "PLAUSIBLE_CONTACT_SPAN_MAX"]


#: Largest ``|sample|`` the estimators accept (:class:`DataError` beyond): the regressions
#: form sums of squares, which must stay finite (``1e100**2`` times 1e9 samples is ~1e209).
#: Larger values are a corrupted column or a unit error, never a measurement.
MAX_ABS_SAMPLE = 1e100

# Plausibility rules for units off by 1000 (a time column in ms, velocities in mm/s,
# positions in mm).  They only add a warning to the result (``IdentResult.warnings``,
# printed by the CLI, collected by the manifest): the estimate is never repaired, and an
# unusual but genuine recording still fits.
#: Longest plausible sample period [s] of a macro-micro recording (< 20 Hz sampling cannot
#: resolve velocity loops of a few Hz; a time column in ms reads as dt = 1 "s" at 1 kHz).
PLAUSIBLE_DT_MAX = 0.05
#: Largest plausible velocity [m/s] of the lowpass2 input/output: a lab's macro and micro
#: velocities stay below ~2 m/s; 100 mm/s read as m/s is 100.
PLAUSIBLE_VELOCITY_MAX = 10.0
#: Plausible moving mass [kg] of an end-effector identified in contact (``m = k_env / D``): a
#: k_env given in N/mm instead of N/m makes it 1000 x too small.
PLAUSIBLE_MASS = (1e-2, 1e2)
#: Largest plausible position span [m] in contact of a stiffness record (the micro's range of
#: motion is a few mm; a deflection of 5 mm read as m is 5).
PLAUSIBLE_CONTACT_SPAN_MAX = 0.05


def _check_magnitude(v: np.ndarray, what: str) -> None:
    """DataError if a sample exceeds :data:`MAX_ABS_SAMPLE` (``what`` starts the message)."""
    if v.size:
        i = int(np.argmax(np.abs(v)))
        if abs(float(v[i])) > MAX_ABS_SAMPLE:
            raise DataError(f"{what} has a value of {float(v[i]):.3g} at sample {i} (|value| must be <= "
                            f"{MAX_ABS_SAMPLE:g}); a corrupted column or a unit error: check the recording")


def _plausibility(exps: Sequence[Experiment], model: str) -> list[str]:
    """Warnings for recordings whose units look off by 1000 (rules: the ``PLAUSIBLE_*`` constants)."""
    out = []
    for i, e in enumerate(exps):
        name = _name(e, i)
        if e.dt > PLAUSIBLE_DT_MAX:
            out.append(f"{name}: sample period dt = {e.dt:.6g} s ({1.0 / e.dt:.4g} Hz) is implausibly long "
                       f"for a macro-micro recording (> {PLAUSIBLE_DT_MAX:g} s): if the time column is in ms "
                       f"(or --rate in kHz), convert it to s - the frequencies are then off by 1000")
        if model == "lowpass2":
            peak = max(float(np.max(np.abs(e.u))), float(np.max(np.abs(e.y))))
            if peak > PLAUSIBLE_VELOCITY_MAX:
                out.append(f"{name}: velocities up to {peak:.4g} m/s are implausible for a macro-micro "
                           f"manipulator (> {PLAUSIBLE_VELOCITY_MAX:g} m/s): if the columns are in mm/s, "
                           f"convert them to m/s (K, zeta, fc are unaffected, the plant's velocity limits are not)")
    return out


def _finite_srivc(res, model: str, names: str) -> None:
    """ConvergenceError if SRIVC returned non-finite parameters or offsets (degenerate data)."""
    vals = np.concatenate([np.ravel(res.theta), np.ravel(np.asarray(res.offsets, dtype=float))])
    if not np.all(np.isfinite(vals)):
        raise ConvergenceError(
            f"identify {model} ({names}): SRIVC returned non-finite parameters or offsets "
            f"(theta {np.array2string(np.asarray(res.theta), precision=4)}; {res.message}); the data do not "
            f"determine the model - check the input/output columns and the sample rate")
