"""Cost-to-go field: scikit-fmm (fast marching) against scipy's Dijkstra on grid graphs.

    python benchmarks/cost_to_go.py [--sizes 150,1000,4000]

On a free square map (cost 1 per mm, 150 mm wide, so the resolution is 150/n mm per
pixel) with the source at (n/3, n/2): the relative error of the field against the exact
Euclidean distance at pixels more than 5 mm from the source, and the time of one field.
Dijkstra runs on an 8- or 16-connected graph (edge cost = mean of its end pixels' costs
× edge length) and is skipped above :data:`DIJKSTRA_MAX` pixels a side (its edge list
alone takes gigabytes).  The numbers in stingnlp/planners/cost_to_go.py come from this.
Benchmarks print; they never assert.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import skfmm
from scipy.sparse import coo_matrix, csgraph

DIJKSTRA_MAX = 1500
OFFSETS_8 = ((0, 1), (1, 0), (1, 1), (1, -1))
OFFSETS_16 = OFFSETS_8 + ((1, 2), (2, 1), (2, -1), (1, -2))


def dijkstra(free, cost, res, source, offsets):
    h, w = free.shape
    idx = np.arange(h * w).reshape(h, w)
    rows, cols, vals = [], [], []
    for di, dj in offsets:
        a = idx[0:h - di, max(0, -dj):w - max(0, dj)]
        b = idx[di:h, max(0, dj):w + min(0, dj)]
        ok = free.ravel()[a.ravel()] & free.ravel()[b.ravel()]
        c = 0.5 * (cost.ravel()[a.ravel()] + cost.ravel()[b.ravel()]) * res * np.hypot(di, dj)
        rows.append(a.ravel()[ok])
        cols.append(b.ravel()[ok])
        vals.append(c[ok])
    g = coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(h * w, h * w))
    return csgraph.dijkstra(g.tocsr(), directed=False, indices=idx[source]).reshape(h, w)


def fmm(free, cost, res, source):
    h, w = free.shape
    ii, jj = np.ogrid[0:h, 0:w]
    phi = np.hypot(ii - source[0], jj - source[1]) * res - 0.5 * res
    t = skfmm.travel_time(np.ma.MaskedArray(phi, ~free), 1.0 / cost, dx=res, order=2)
    return np.ma.filled(t, np.inf) + 0.5 * res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", default="150,1000,4000")
    args = ap.parse_args(argv)
    print("| n | method | time s | median rel. error | max rel. error |")
    print("|---|---|---|---|---|")
    for n in (int(v) for v in args.sizes.split(",")):
        free = np.ones((n, n), bool)
        cost = np.ones((n, n))
        res = 150.0 / n
        src = (n // 3, n // 2)
        ii, jj = np.mgrid[0:n, 0:n]
        eu = np.hypot(ii - src[0], jj - src[1]) * res
        far = eu > 5.0
        runs = [("scikit-fmm order 2", lambda: fmm(free, cost, res, src))]
        if n <= DIJKSTRA_MAX:
            runs += [("dijkstra 8", lambda: dijkstra(free, cost, res, src, OFFSETS_8)),
                     ("dijkstra 16", lambda: dijkstra(free, cost, res, src, OFFSETS_16))]
        for name, fn in runs:
            t0 = time.perf_counter()
            d = fn()
            dt = time.perf_counter() - t0
            rel = np.abs(d[far] - eu[far]) / eu[far]
            print(f"| {n} | {name} | {dt:.3f} | {100 * np.median(rel):.2f} % | {100 * rel.max():.2f} % |", flush=True)


if __name__ == "__main__":
    main()
