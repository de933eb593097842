"""What the command line prints on stdout: the one-path summary of ``plan`` and the
table of runs of ``select``."""

from __future__ import annotations

import sys


def fmt(v, spec="{:.4g}"):
    return "n/a" if v is None else spec.format(v)


def summary(result, method, case_name, total_time, out=None, report=None):
    """What a user reads on stdout.  The clearance is the validator's
    ``measured.min_clearance`` (the number written in the file), not the planner's."""
    c = result.costs
    measured = dict(report.measured) if report is not None else {}
    lines = [f"method:        {method}" + (f" (case {case_name})" if case_name else ""),
             f"status:        {result.status.value}" + (f"  {result.message}" if result.message and not result.ok else "")]
    if result.path is not None and result.ok and report is not None:
        lines += [
            f"length:        {fmt(c.get('length'), '{:.2f}')} mm",
            f"min clearance: {fmt(measured.get('min_clearance'), '{:.3f}')} mm (validator: probe wall to 'avoid')",
            f"risk:          {fmt(c.get('risk'), '{:.3f}')} mm (∫ risk ds)",
            f"max |κ|:       {fmt(c.get('max_kappa'), '{:.5f}')} 1/mm",
            f"max |κ'|:      {fmt(c.get('max_kappa_rate'), '{:.3g}')} 1/mm²",
        ]
    lines.append(f"time:          {result.time:.2f} s planning, {total_time:.2f} s total")
    print("\n".join(lines), file=out or sys.stdout)


def runs_table(results, seeds, verdicts, selection, reports) -> str:
    """Every run: seed, status, costs, C_total and rank (``-`` for runs without a valid
    path; ties share a rank, see :data:`stingnlp.select.TIE_TOL`)."""
    rank = {i: selection.rank_of(i) for i in selection.ranking} if selection is not None else {}
    cand = {c.index: c for c in selection.candidates} if selection is not None else {}
    rows = [f"{'run':>3} {'seed':>5} {'status':<15} {'length':>8} {'min_clear':>9} {'risk':>8} "
            f"{'Ca':>9} {'Ca_prime':>9} {'time_s':>7} {'C_total':>8} {'rank':>4}"]
    for k, (res, seed, verdict) in enumerate(zip(results, seeds, verdicts)):
        c = res.costs if verdict == "valid" else {}
        status = res.status.value if verdict == "valid" or not res.ok else verdict
        num = (lambda key, spec: format(c[key], spec) if key in c else "-")
        total = f"{cand[k].total:8.4f}" if k in cand else f"{'-':>8}"
        rows.append(f"{k:>3} {seed:>5} {status:<15} {num('length', '8.2f'):>8} {num('min_clearance', '9.3f'):>9} "
                    f"{num('risk', '8.3f'):>8} {num('Ca', '9.3g'):>9} {num('Ca_prime', '9.3g'):>9} "
                    f"{res.time:7.2f} {total} {rank.get(k, '-'):>4}")
    return "\n".join(rows)
