"""Monte Carlo over the identification: plants drawn around the identified one
(``docs/experiments.md``, "Studies", Monte Carlo).

Two sources, named apart:

- ``"estimation"``: how well the recordings pin the parameters down.  The plant takes the mean
  of each role's fits over its datasets (``docs/identification.md``), so its estimation error
  is the mean of independent fit errors: covariance ``sum_i C_i / n^2`` over the role's
  datasets, ``C_i`` each fit's ``param_cov`` (under coloured noise the AR-noise sandwich).
- ``"workspace"``: how much the plant changes over the robot's workspace.  The groups'
  ``param_cov`` (the sample covariance over the datasets of a role, i.e. over the positions
  the macro and stiffness sweeps were recorded at; a role with one dataset has only its
  estimator's covariance).

Either way a draw is ``nominal + L z`` per axis and role, ``z`` standard normal, ``L L^T`` the
covariance (by its eigen-decomposition: a fixed parameter's zero row stays exactly nominal).
Parameters: macro and micro_active ``K, zeta, fc_hz``; the nominal flexure ``m, c, k``; the
environment ``k_env``.  The robot interface and the macro variants are not drawn.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Mapping, Sequence

import numpy as np

from ..errors import DataError, PlantError
from ..models import Environment, Flexure, LowPass2, Plant

__all__ = ["ROLE_PARAMS", "DrawModel", "draw_model", "draw_plant"]

#: The drawn parameters of each role.
ROLE_PARAMS = {"macro": ("K", "zeta", "fc_hz"), "micro_active": ("K", "zeta", "fc_hz"),
               "flexure": ("m", "c", "k"), "env": ("k_env",)}


@dataclass(frozen=True)
class DrawModel:
    """Per ``(axis, role)``: parameter names and the factor ``L`` (``L L^T`` the covariance)."""

    source: str
    factors: Mapping[tuple[str, str], tuple[tuple[str, ...], np.ndarray]]

    def columns(self) -> list[str]:
        return [f"mc_{a}_{r}_{n}" for (a, r), (names, _) in sorted(self.factors.items()) for n in names]


def _sub(pc: Mapping[str, Any] | None, names: Sequence[str], where: str) -> np.ndarray:
    if pc is None:
        raise DataError(f"{where}: no param_cov; identify with a current mmtool (mmtool identify --report-json)")
    have = list(pc["names"])
    missing = [n for n in names if n not in have]
    if missing:
        raise DataError(f"{where}: param_cov has no {', '.join(missing)} (has {', '.join(have)})")
    idx = [have.index(n) for n in names]
    M = np.asarray(pc["matrix"], dtype=float)[np.ix_(idx, idx)]
    if not np.all(np.isfinite(M)):
        raise DataError(f"{where}: param_cov is not finite")
    return 0.5 * (M + M.T)


def _factor(C: np.ndarray) -> np.ndarray:
    w, V = np.linalg.eigh(C)
    return V * np.sqrt(np.clip(w, 0.0, None))


def _nominal_variant(plant: Plant, axis: str) -> str | None:
    a = plant.axes[axis]
    for name, f in a.flexure_variants.items():
        if f == a.flexure:
            return name
    return None


def draw_model(identify: Mapping[str, Any], source: str, *, src: str = "identify") -> DrawModel:
    """The perturbation of every axis and role from an identification results document
    (``mmtool identify MANIFEST --report-json``).

    Raises
    ------
    DataError
        No plant, or a role without datasets or ``param_cov``.
    """
    if identify.get("plant") is None:
        raise DataError(f"{src}: no identified plant in the results; the identification must be complete")
    plant = Plant.from_dict(identify["plant"], source=f"{src}: plant")
    datasets = identify.get("datasets") or []
    groups = identify.get("groups") or []
    out: dict[tuple[str, str], tuple[tuple[str, ...], np.ndarray]] = {}
    for ax in plant.axes:
        variant = _nominal_variant(plant, ax)
        for role, names in ROLE_PARAMS.items():
            mine = [d for d in datasets if d.get("axis") == ax and d.get("role") == role
                    and (role != "flexure" or variant is None or d.get("variant") == variant)]
            if role == "env":
                ref = {d.get("k_env_from") for d in datasets if d.get("axis") == ax and d.get("role") == "flexure"
                       and (variant is None or d.get("variant") == variant)} - {None}
                mine = [d for d in mine if d.get("id") in ref] or mine
            if not mine:
                continue  # e.g. k_env given to the flexure datasets: not drawn
            where = f"{src}: axis {ax} {role}"
            if source == "estimation":
                C = sum(_sub((d.get("result") or {}).get("param_cov"), names, f"{where} dataset {d.get('id')}")
                        for d in mine) / len(mine) ** 2
            else:
                g = [g for g in groups if g.get("axis") == ax and g.get("role") == role
                     and (role != "flexure" or variant is None or g.get("variant") == variant)]
                if not g:
                    raise DataError(f"{where}: no group summary in the results")
                C = _sub(g[0].get("param_cov"), names, f"{where} group")
            out[(ax, role)] = (tuple(names), _factor(np.atleast_2d(C)))
    return DrawModel(source=source, factors=out)


def draw_plant(plant: Plant, model: DrawModel, seed: np.random.SeedSequence) -> tuple[Plant, dict[str, float]]:
    """One draw around ``plant``: the perturbed plant and the drawn values by column name.

    Raises
    ------
    PlantError
        A draw that is not a physical plant (a negative stiffness...): the draw is reported,
        never clipped.
    """
    rng = np.random.default_rng(seed)
    axes = dict(plant.axes)
    drawn: dict[str, float] = {}
    for (ax, role), (names, L) in sorted(model.factors.items()):
        if ax not in axes:
            continue
        a = axes[ax]
        delta = L @ rng.standard_normal(L.shape[1])
        if role in ("macro", "micro_active"):
            m: LowPass2 = getattr(a, role)
            base = {"K": m.K, "zeta": m.zeta, "fc_hz": m.wc / (2.0 * np.pi)}
        elif role == "flexure":
            base = {"m": a.flexure.m, "c": a.flexure.c, "k": a.flexure.k}
        else:
            base = {"k_env": a.env.k_env}
        v = {n: float(base[n] + d) for n, d in zip(names, delta)}
        drawn.update({f"mc_{ax}_{role}_{n}": x for n, x in v.items()})
        try:
            if role in ("macro", "micro_active"):
                a = replace(a, **{role: LowPass2.from_fc_hz(v["K"], v["zeta"], v["fc_hz"])})
            elif role == "flexure":
                f = Flexure(m=v["m"], c=v["c"], k=v["k"])
                nom = _nominal_variant(plant, ax)
                fv = dict(a.flexure_variants)
                if nom is not None:
                    fv[nom] = f
                a = replace(a, flexure=f, flexure_variants=fv)
            else:
                a = replace(a, env=Environment(v["k_env"]))
        except (PlantError, ValueError) as e:
            raise PlantError(f"Monte Carlo draw: axis {ax} {role} {v} is not physical ({e})") from None
        axes[ax] = a
    return replace(plant, axes=axes), drawn
