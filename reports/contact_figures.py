"""The report's contact-state page: one per design, drawn from what its tune JSON stores.

:func:`contact_certificate` plots the spectral radius of the sampled loop over ``k_env``
(``"k_env_sweep"``) on a log axis, the contact states marked (``"contact_states"``), the stable
range shaded (``"stable_k_env_range"``), and lists per state the stability, the worst disk
margin and the rigid-body modes with their consequence (``docs/tuning.md`` section 10).  It
imports nothing from :mod:`mmtool.tuning`: the tune file is the interface.
"""

from __future__ import annotations

import math
import textwrap
from typing import Any, Mapping

import numpy as np
from matplotlib import rc_context
from matplotlib.figure import Figure

from .figures import STYLE, TRANSITIONS_NOTE, _arch_color, _empty_note, _figure, _num, _tune_label, as_dict

__all__ = ["contact_certificate", "DISK_WARN"]

#: The disk margin below which the page flags a loop (the tuner's warning level).
DISK_WARN = 0.4


def _state_line(st: Mapping[str, Any]) -> str:
    loops = st.get("margins") if isinstance(st.get("margins"), Mapping) else {}
    disk = ", ".join(f"{k} α {_num(m.get('disk_alpha')):.3g}" + (" (LOW)" if _num(m.get("disk_alpha")) < DISK_WARN
                                                                  else "")
                     for k, m in loops.items() if isinstance(m, Mapping))
    head = (f"{st.get('label')}: k_env {_num(st.get('k_env')):.4g} N/m ({_num(st.get('factor')):.3g} x), "
            f"{'stable' if st.get('stable') else 'UNSTABLE'}, pole modulus {_num(st.get('spectral_radius')):.6f}")
    rigid = st.get("rigid_modes") or []
    if rigid:
        head += "; marginal at z = 1: " + "; ".join(f"{r.get('state')} ({r.get('consequence')})" for r in rigid)
    return head + (f"; disk margins {disk}" if disk else "")


def contact_certificate(tune: Any, *, title: str | None = None) -> Figure:
    """Spectral radius over ``k_env`` of one design, its contact states and what each means."""
    t = as_dict(tune)
    label, axis = _tune_label(t), t.get("axis", "x")
    states = t.get("contact_states") if isinstance(t.get("contact_states"), list) else []
    sweep = t.get("k_env_sweep") if isinstance(t.get("k_env_sweep"), Mapping) else {}
    with rc_context(STYLE):
        fig = _figure(title or f"Tuning, axis {axis}: {label} in every contact state")
        if not states or not sweep:
            _empty_note(fig.add_subplot(), f"{label}, axis {axis}: no contact-state certificate in the tune file "
                                           f"(an older mmtool's); rerun mmtool tune")
            return fig
        ax, tx = fig.subplots(2, 1, height_ratios=[3.0, 2.2])
        k = np.asarray(sweep.get("k_env", []), float)
        r = np.asarray(sweep.get("spectral_radius", []), float)
        nominal = next((_num(s.get("k_env")) for s in states if _num(s.get("factor")) == 1.0), math.nan)
        pos = k > 0
        col = _arch_color(t.get("arch", ""))
        x = k[pos] / nominal
        ax.semilogx(x, r[pos], color=col, lw=1.5, marker=".", ms=3, label="spectral radius of the sampled loop")
        ax.axhline(1.0, color="#d62728", lw=0.9, ls="--", label="|z| = 1 (stability limit)")
        for lo, hi in t.get("stable_k_env_range") or []:
            lo_x = max(_num(lo) / nominal, x[0] if x.size else 1e-4)
            ax.axvspan(lo_x, _num(hi) / nominal, color="#2ca02c", alpha=0.08)
        for i, s in enumerate(states):
            f, rho = _num(s.get("factor")), _num(s.get("spectral_radius"))
            xs = f if f > 0 else (x[0] if x.size else 1e-4)
            ax.plot([xs], [rho], "o" if s.get("stable") else "X", color="#2ca02c" if s.get("stable") else "#d62728",
                    ms=8, mfc="white" if s.get("stable") else "#d62728", mew=1.5)
            ax.annotate(str(s.get("label")) + (" (k_env = 0, drawn at the left edge)" if f == 0 else ""),
                        (xs, rho), textcoords="offset points", xytext=(4, 6 + 11 * (i % 3)), fontsize=8,
                        arrowprops={"arrowstyle": "-", "color": "0.6", "lw": 0.5})
        ax.set_xlabel("k_env / nominal k_env [-]  (green band: stable)")
        ax.set_ylabel("largest |z| [-]")
        ax.legend(loc="lower right", fontsize=8)
        ax.set_title("stable for k_env/nominal in " + (", ".join(
            f"[{_num(lo) / nominal:.3g}, {_num(hi) / nominal:.3g}]" for lo, hi in t.get("stable_k_env_range") or [])
            or "none of the sweep") + f"; tuned for {', '.join(t.get('tuned_contact_states') or [])}; synthesis on "
            f"{', '.join(t.get('synthesis_contact_states') or [])}", loc="left", fontsize=9)
        tx.axis("off")
        width = 150  # monospace characters that fit the page at 7.5 pt
        lines = [w for s in states for w in textwrap.wrap(_state_line(s), width=width, subsequent_indent="    ")]
        warn = [w for wl in t.get("warnings") or [] for w in textwrap.wrap("WARNING: " + wl, width=width,
                                                                        subsequent_indent="    ")]
        lines += warn + textwrap.wrap(TRANSITIONS_NOTE, width=width)
        tx.text(0.0, 1.0, "\n".join(lines), transform=tx.transAxes, va="top", ha="left", fontsize=7.5,
                family="monospace")
    return fig
