"""Profiles of a path along its arc length: κ(s), κ'(s) and the risk under it, with
the probe's bounds (drawn by :mod:`stingnlp.plot` too; imports matplotlib only when a
new figure is needed)."""

from __future__ import annotations

#: Line style of a path.
PATH_STYLE = {"color": "tab:blue", "lw": 2.0}


def _axes(ax):
    if ax is not None:
        return ax
    import matplotlib.pyplot as plt

    _, ax = plt.subplots()
    return ax


# ---------------------------------------------------------------------- profiles along s
#: Room (fraction of the bound) left beyond ±bound for the bound lines' labels.
BOUND_HEADROOM = 0.3


def _bound_lines(ax, bound, labels):
    """Dashed ±bound lines, each labelled in the band beyond it (a valid path's curve
    stays between the lines, so the labels never cover it).  ``labels`` is
    ``(legend label, text above +bound, text below −bound)``."""
    legend, upper, lower = labels
    ax.axhline(bound, color="tab:red", ls="--", lw=1, label=legend)
    ax.axhline(-bound, color="tab:red", ls="--", lw=1)
    lo, hi = ax.get_ylim()
    room = (1.0 + BOUND_HEADROOM) * bound
    ax.set_ylim(min(lo, -room), max(hi, room))
    for sign, va, text in ((1, "bottom", upper), (-1, "top", lower)):
        ax.annotate(text, xy=(0.99, sign * bound), xycoords=("axes fraction", "data"), ha="right", va=va,
                    color="tab:red", fontsize="small", xytext=(0, 2 * sign), textcoords="offset points")


def _kappa_label(probe) -> tuple:
    k = probe.kappa_max
    return (rf"$\pm\kappa_{{max}}$ = ±{k:.4g} 1/mm", rf"$+\kappa_{{max}}$ = 1/rmin = {k:.4g} 1/mm",
            rf"$-\kappa_{{max}}$ = {-k:.4g} 1/mm")


def _rate_label(probe) -> tuple:
    r = probe.kappa_rate_max
    return (rf"$\pm\kappa'_{{max}}$ = ±{r:.4g} 1/mm²", rf"$+\kappa'_{{max}}$ = {r:.4g} 1/mm²",
            rf"$-\kappa'_{{max}}$ = {-r:.4g} 1/mm²")


def curvature(p, probe, ax=None, *, bounds: bool = True, **style):
    """κ(s) in 1/mm with the ±κmax = ±1/rmin lines (``bounds=False``: without them)."""
    ax = _axes(ax)
    ax.plot(p.s, p.kappa, **dict(PATH_STYLE, **style))
    if bounds:
        _bound_lines(ax, probe.kappa_max, _kappa_label(probe))
    ax.set_xlabel("s [mm]")
    ax.set_ylabel(r"$\kappa$ [1/mm]")
    return ax


def curvature_rate(p, probe, ax=None, *, geometric: bool = False, bounds: bool = True, **style):
    """κ'(s) in 1/mm² with the ±kappa_rate_max lines (``bounds=False``: without them).

    The stored κ differenced along s by default; ``geometric=True`` plots the
    validator's estimate from the positions alone instead.
    """
    ax = _axes(ax)
    if geometric:
        from .validate import geometric_curvature

        _, _, s, rate = geometric_curvature(p)
    else:
        s, rate = 0.5 * (p.s[1:] + p.s[:-1]), p.kappa_rate
    ax.plot(s, rate, **dict(PATH_STYLE, **style))
    if bounds:
        _bound_lines(ax, probe.kappa_rate_max, _rate_label(probe))
    ax.set_xlabel("s [mm]")
    ax.set_ylabel(r"$\kappa'$ [1/mm$^2$]")
    return ax


def risk_along(p, cs, ax=None, **style):
    """Raw risk (level/5) of the map under the path against s, levels named on the axis."""
    from .cspace import LEVEL_NAMES

    ax = _axes(ax)
    ax.step(p.s, cs.risk_at(p.x, p.y), where="mid", **dict(PATH_STYLE, **style))
    ax.set_yticks([i / 5 for i in range(6)])
    ax.set_yticklabels(LEVEL_NAMES)
    ax.set_ylim(-0.05, 1.05)
    ax.set_xlabel("s [mm]")
    ax.set_ylabel("risk")
    return ax
