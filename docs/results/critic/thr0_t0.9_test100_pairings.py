"""sp-critic+pp with volume bias 0 and threshold 0.9 (threshold0_selection.txt) against the earlier runs on the same
test cases (paired mean +- 95 % t-interval): python docs/results/critic/thr0_t0.9_test100_pairings.py"""
import json
import numpy as np
from scipy import stats
def rows(p, m): return {c['case']: c for c in json.load(open(p))['methods'][m]['cases']}
def diff(a, b, key):
    ks = sorted(a.keys() & b.keys()); d = np.array([a[k][key] - b[k][key] for k in ks])
    return d.mean(), stats.t.ppf(0.975, len(d) - 1) * d.std(ddof=1) / np.sqrt(len(d)), len(ks)
for s, pairings in (("hard", "docs/results/default_bias1/pairings_hard.json"), ("easy", "docs/results/default_bias1/pairings100_easy.json")):
    new = rows(f"docs/results/critic/thr0_t0.9_test100_{s}.json", "sp-critic+pp")
    refs = [(f"docs/results/critic/bias0_test100_{s}.json", "sp-critic+pp"), (f"docs/results/critic/test100_{s}.json", "sp-critic+pp"), (f"docs/results/worker_dagger/sp100_{s}.json", "sp-pp")]
    refs += [(f"docs/results/pp100_{s}.json", m) for m in ("bbox-hm", "random+hm", "volume+hm")]
    refs += [(f"docs/results/worker_dagger/test100_{s}.json", "bbox-pp")]
    refs += [(pairings, m) for m in json.load(open(pairings))["methods"] if m not in ("sp-pp", "bbox-pp", "sp-hm")]
    print(s)
    for path, m in refs:
        out = [diff(new, rows(path, m), k) for k in ("packed", "objective", "compactness", "stability")]
        print(f"  sp-critic+pp - {m:22s} [{path.split('/')[-1]}] n={out[0][2]}: " + "; ".join(f"{k} {mu:+.3f} ± {ci:.3f}" for k, (mu, ci, _) in zip(("obj", "J", "C", "S"), out)))
