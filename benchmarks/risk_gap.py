"""Why the NLP's risk is above OMPL BIT*-risk's on a case: corridor, local optimum or metric.

Both numbers in ``compare.py`` are the same function of the path, ∫ raw risk ds
(:func:`stingnlp.path.path_costs`: risk = level/5 of the pixel under each sample, at
ds = 0.5 mm).  BIT*-risk minimises α·L + γ·∫ raw risk ds; the NLP minimises
α·L/D − β·c_min/C + γ·∫ smoothed risk ds/D + ε·∫(κ'/κ'max)² ds/D, with the risk blurred
by a Gaussian (σ = :data:`stingnlp.cspace.RISK_SIGMA_MM`) so that it is differentiable.
For each (case, seed) where both have a valid path (κ' off for BIT*), this module
says which of three causes explains a gap:

* ``corridor`` — the two paths are in different corridors (a generator of
  :func:`stingnlp.planners.corridors.class_generators` lies between them): a corridor
  the warm starts did not offer, or one where the NLP's optimum is worse;
* ``metric`` — the same corridor, and on the NLP's own field the NLP's path costs no
  more than BIT*'s (α·L + γ·∫ smoothed risk ds within :data:`SAME_COST` of it; the
  clearance and κ' terms aside): the NLP did its job; the blur of the field hides the
  difference the raw map shows (narrow low-risk channels, boundaries between levels);
* ``local optimum`` — the same corridor, and the NLP warm-started from BIT*-risk's path
  alone (``resolve``) reaches a lower objective J than its own answer: it stopped at a
  worse point of the same corridor, and a better warm start would have found more;
* ``objective`` — the same corridor, a higher smoothed cost, and the NLP started from
  BIT*'s path returns to (or above) its own J: its other terms (the clearance reward,
  the κ' bound and regulariser) prefer its path.

Without ``resolve`` the last two are reported together as ``objective or local optimum``.
"""

from __future__ import annotations

import statistics

import numpy as np

#: Planners whose paths are kept for the attribution.
GAP_PLANNERS = ("nlp", "ompl-bitstar-risk")
#: Ratios above this are listed case by case (the issue's "no case above 1.05×").
LIST_ABOVE = 1.05
#: Relative margin within which two smoothed costs count as the same (the NLP also holds
#: κ' ≤ κ'max and rewards clearance, which BIT*'s Dubins paths do not).
SAME_COST = 0.01
#: Relative decrease of J from BIT*'s warm start that counts as a better local optimum.
RESOLVE_GAIN = 1e-4


def smoothed_risk(path, cspace) -> float:
    """∫ risk ds on the NLP's smoothed field (its CasADi B-spline), trapezoid at the samples."""
    v = np.asarray(cspace.risk_function(np.vstack([path.x, path.y]))).ravel()
    return float(np.trapezoid(v, path.s))


def attribute(records, paths, cspace_of, resolve=None) -> list[dict]:
    """One row per (case, seed) with a valid nlp path and a valid (κ' off) BIT*-risk path.

    Parameters
    ----------
    records : list of dict
        compare.py's run records.
    paths : dict
        ``(case id, seed, planner) -> Path`` for :data:`GAP_PLANNERS`.
    cspace_of : callable
        ``case id -> ConfigurationSpace`` (the one the runs used).
    resolve : callable, optional
        ``(case id, seed, path) -> (J, raw risk)`` of the NLP warm-started from ``path``
        alone (or None if it finds nothing); called for the same-corridor pairs above
        :data:`LIST_ABOVE` only.
    """
    from stingnlp.planners.corridors import class_generators, same_corridor
    from stingnlp.weights import NLP_WEIGHTS

    alpha, _, gamma = NLP_WEIGHTS

    rec = {(r["case"], r["seed"], r["planner"]): r for r in records}
    gens = {}
    rows = []
    for (cid, seed, planner), p in sorted(paths.items(), key=lambda kv: (kv[0][0], kv[0][1], kv[0][2])):
        if planner != "nlp":
            continue
        a, b = rec.get((cid, seed, "nlp")), rec.get((cid, seed, "ompl-bitstar-risk"))
        q = paths.get((cid, seed, "ompl-bitstar-risk"))
        if not (a and b and q is not None and a["valid"] and not a.get("fallback") and b["valid_no_rate"]
                and b["risk"] > 0):
            continue
        cs = cspace_of(cid)
        if id(cs) not in gens:
            gens[id(cs)] = class_generators(cs)
        same = same_corridor(cs, p, q, gens[id(cs)])
        sa, sb = smoothed_risk(p, cs), smoothed_risk(q, cs)
        ratio, sratio = a["risk"] / b["risk"], sa / sb if sb > 0 else float("nan")
        cratio = (alpha * a["length"] + gamma * sa) / (alpha * b["length"] + gamma * sb)
        again = None
        if same and ratio > LIST_ABOVE and resolve is not None and a.get("objective") is not None:
            again = resolve(cid, seed, q)
        if not same:
            cause = "corridor"
        elif again is not None and again[0] < a["objective"] * (1.0 - RESOLVE_GAIN):
            cause = "local optimum"
        elif cratio <= 1.0 + SAME_COST:
            cause = "metric"
        else:
            cause = "objective" if again is not None else "objective or local optimum"
        rows.append({"case": cid, "seed": seed, "ratio": ratio, "smoothed_ratio": sratio, "cost_ratio": cratio,
                     "same_corridor": same, "nlp_objective": a.get("objective"),
                     "from_bit_objective": again[0] if again else None,
                     "from_bit_risk": again[1] if again else None,
                     "nlp_risk": a["risk"], "bit_risk": b["risk"], "nlp_smoothed": sa, "bit_smoothed": sb,
                     "nlp_length": a["length"], "bit_length": b["length"], "cause": cause})
    return rows


def render(rows) -> list[str]:
    """Markdown lines: the summary, then every (case, seed) above :data:`LIST_ABOVE`."""
    if not rows:
        return []
    L = ["\n## nlp vs BIT*-risk: where the risk gap comes from\n"]
    L.append("Both risks are ∫ raw risk ds of the path (the table's column); *smoothed* is the same "
             "integral on the NLP's blurred risk field (what its objective sees); the *smoothed cost* is "
             "α·L + γ·∫ smoothed risk ds with the NLP's default weights. Cause: see "
             "`benchmarks/risk_gap.py`.\n")
    med = statistics.median(r["ratio"] for r in rows)
    smed = statistics.median(r["smoothed_ratio"] for r in rows)
    L.append(f"- {len(rows)} pairs: raw-risk ratio median {med:.3f}, max {max(r['ratio'] for r in rows):.3f}; "
             f"smoothed-risk ratio median {smed:.3f}, max {max(r['smoothed_ratio'] for r in rows):.3f}; "
             f"smoothed-cost ratio median {statistics.median(r['cost_ratio'] for r in rows):.3f}, "
             f"max {max(r['cost_ratio'] for r in rows):.3f}; "
             f"same corridor in {sum(r['same_corridor'] for r in rows)} of {len(rows)}.")
    above = [r for r in rows if r["ratio"] > LIST_ABOVE]
    kinds = ("corridor", "local optimum", "metric", "objective", "objective or local optimum")
    counts = {c: sum(r["cause"] == c for r in above) for c in kinds if any(r["cause"] == c for r in above)}
    L.append(f"- above {LIST_ABOVE}×: {len(above)} pairs; " + ", ".join(f"{k} {v}" for k, v in counts.items()))
    if above:
        L.append("\n| case | seed | risk ratio | smoothed ratio | smoothed cost ratio | same corridor | "
                 "nlp risk / smoothed / length | "
                 "BIT*-risk risk / smoothed / length | nlp J / J from BIT*'s path (its risk) | cause |")
        L.append("|---|---|---|---|---|---|---|---|---|---|")
        for r in above:
            L.append(f"| {r['case']} | {r['seed']} | {r['ratio']:.3f} | {r['smoothed_ratio']:.3f} | "
                     f"{r['cost_ratio']:.3f} | "
                     f"{'yes' if r['same_corridor'] else 'no'} | {r['nlp_risk']:.2f} / {r['nlp_smoothed']:.2f} / "
                     f"{r['nlp_length']:.1f} | {r['bit_risk']:.2f} / {r['bit_smoothed']:.2f} / "
                     f"{r['bit_length']:.1f} | {_j(r)} | {r['cause']} |")
    return L


def _j(r) -> str:
    if r.get("nlp_objective") is None:
        return "–"
    if r.get("from_bit_objective") is None:
        return f"{r['nlp_objective']:.5f} / –"
    return f"{r['nlp_objective']:.5f} / {r['from_bit_objective']:.5f} ({r['from_bit_risk']:.2f})"
