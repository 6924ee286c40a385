"""sp-critic+pp of one critic run against the earlier runs on the same test cases (paired mean +- 95 % t-interval).

    python docs/results/critic/pairings.py RUN [EARLIER ...]

RUN, EARLIER: stems of the critic runs here (STEM_{hard,easy}.json, method sp-critic+pp); every other reference is a
heuristic or learned run of the same 100 (hard side-contact pairings: 30) test cases. The records:
    test100                                   -> test100_pairings.txt (threshold 0.7, bias 1; bias_rule.txt
                                                 names its former script, test100_pairings.py)
    bias0_test100 test100                     -> bias0_test100_pairings.txt
    thr0_t0.9_test100 bias0_test100 test100   -> thr0_t0.9_test100_pairings.txt (the sp-pp of 2026-12-25)
"""
import json
import sys

import numpy as np
from scipy import stats

PAIRINGS = {"hard": "docs/results/default_bias1/pairings_hard.json", "easy": "docs/results/default_bias1/pairings100_easy.json"}


def rows(path, method):
    return {c["case"]: c for c in json.load(open(path))["methods"][method]["cases"]}


def diff(a, b, key):
    ks = sorted(a.keys() & b.keys())
    d = np.array([a[k][key] - b[k][key] for k in ks])
    return d.mean(), stats.t.ppf(0.975, len(d) - 1) * d.std(ddof=1) / np.sqrt(len(d)), len(ks)


run, earlier = sys.argv[1], sys.argv[2:]
for s, pairings in PAIRINGS.items():
    new = rows(f"docs/results/critic/{run}_{s}.json", "sp-critic+pp")
    refs = [(f"docs/results/critic/{stem}_{s}.json", "sp-critic+pp") for stem in earlier]
    refs += [(f"docs/results/worker_dagger/sp100_{s}.json", "sp-pp")]
    refs += [(f"docs/results/pp100_{s}.json", m) for m in ("bbox-hm", "random+hm", "volume+hm")]
    refs += [(f"docs/results/worker_dagger/test100_{s}.json", "bbox-pp")]
    refs += [(pairings, m) for m in json.load(open(pairings))["methods"] if m not in ("sp-pp", "bbox-pp", "sp-hm")]
    print(s)
    for path, m in refs:
        out = [diff(new, rows(path, m), k) for k in ("packed", "objective", "compactness", "stability")]
        print(f"  sp-critic+pp - {m:22s} [{path.split('/')[-1]}] n={out[0][2]}: "
              + "; ".join(f"{k} {mu:+.3f} ± {ci:.3f}" for k, (mu, ci, _) in zip(("obj", "J", "C", "S"), out)))
