"""Compare two runs of ``reproduce.py`` made under different planner settings, on one normalisation.

Table 2 normalises each scenario among its own six runs, so two reproductions under different
settings (say the two ANCP readings, ``--set ancp_normalisation=none``) cannot be compared through
their reports. This script pools every front of a scenario from both output folders, normalises by
the ideal and nadir of that pool (reference point 1.1), and compares each run label between the two
folders with a paired Wilcoxon signed-rank test over the scenarios they share.

    python benchmarks/reproduce.py --out /tmp/a
    python benchmarks/reproduce.py --out /tmp/b --set ancp_normalisation=none
    python benchmarks/compare_settings.py /tmp/a /tmp/b

The table goes to stdout and to ``benchmarks/results/SETTINGS_COMPARISON.md`` (``--out``).
"""

from __future__ import annotations

import argparse
import json
import pickle
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def load_runs(folder: Path) -> tuple[dict[str, Any], dict[tuple[str, str], np.ndarray]]:
    """The ``meta`` of a reproduce output folder and its fronts by (scenario, label).

    Raises
    ------
    SystemExit
        The folder holds no ``results.json`` or no stored runs.
    """
    res = folder / "results.json"
    if not res.is_file():
        raise SystemExit(f"{folder}: no results.json (run benchmarks/reproduce.py --out {folder} first)")
    meta = json.loads(res.read_text())["meta"]
    runs = folder / "runs" / meta["map"]
    fronts: dict[tuple[str, str], np.ndarray] = {}
    newest: dict[tuple[str, str], float] = {}
    for f in sorted(runs.glob("*.pkl")):
        r = pickle.loads(f.read_bytes())
        key = (r["scenario"], r["label"])
        # a folder reused across planner versions keeps older runs too: the newest one counts
        if r.get("error") or f.stat().st_mtime < newest.get(key, -1.0):
            continue
        newest[key] = f.stat().st_mtime
        fronts[key] = np.asarray(r["F"], dtype=float)[np.asarray(r["feasible"], dtype=bool)]
    if not fronts:
        raise SystemExit(f"{runs}: no stored runs")
    return meta, fronts


def compare(a: dict[tuple[str, str], np.ndarray], b: dict[tuple[str, str], np.ndarray]
            ) -> dict[str, dict[str, Any]]:
    """Per label: HV per shared scenario in A and B on the pooled normalisation, and the test."""
    from scipy.stats import wilcoxon

    from missionplanner import metrics

    scenarios = sorted({s for s, _ in a} & {s for s, _ in b})
    # Fig. 8 labels are offsets from each run's own ANCP count, which the settings may change
    labels = sorted(lab for lab in {lab for _, lab in a} & {lab for _, lab in b} if not lab.startswith("n_p"))
    out: dict[str, dict[str, Any]] = {}
    for lab in labels:
        ha, hb = [], []
        for s in scenarios:
            if (s, lab) not in a or (s, lab) not in b:
                continue
            pool = [f for d in (a, b) for (sc, _), f in d.items() if sc == s and len(f)]
            ideal, nadir = metrics.common_bounds(pool)
            ha.append(metrics.hypervolume(a[s, lab], ideal=ideal, nadir=nadir) if len(a[s, lab]) else 0.0)
            hb.append(metrics.hypervolume(b[s, lab], ideal=ideal, nadir=nadir) if len(b[s, lab]) else 0.0)
        x, y = np.array(ha), np.array(hb)
        p = float(wilcoxon(x, y).pvalue) if len(x) and np.any(x != y) else 1.0
        out[lab] = {"a": x, "b": y, "p": p, "a_better": int((x > y).sum()), "n": len(x)}
    return out


def _describe(meta: dict[str, Any]) -> str:
    o = meta.get("overrides") or {}
    return ", ".join(f"{k}={v!r}" for k, v in o.items()) if o else "defaults"


def _command(meta: dict[str, Any]) -> str:
    """The invocation that ran the folder's runs: its last full run if this report only re-read them."""
    full = meta.get("last_full_run") or {}
    return str(full.get("command") or meta.get("command", ""))


def table(result: dict[str, dict[str, Any]], meta_a: dict[str, Any], meta_b: dict[str, Any]) -> str:
    L = [f"# Planner settings compared — {meta_a['map']}, {meta_a['evaluations']} evaluations per run\n",
         f"A: `{_command(meta_a)}` ({_describe(meta_a)}, commit `{meta_a.get('commit', '?')}`)  ",
         f"B: `{_command(meta_b)}` ({_describe(meta_b)}, commit `{meta_b.get('commit', '?')}`)\n",
         "HV of each run's front, objectives normalised per scenario by the ideal and nadir of every front of "
         "that scenario in A and B together (reference point 1.1; not rescaled to best/worst), mean over "
         "the shared scenarios (the pool holds the Fig. 8 runs too; they are not compared, their n_p "
         "offsets refer to different ANCP counts); p: paired two-sided Wilcoxon signed-rank (`scipy.stats.wilcoxon`).\n",
         "| run | HV A | HV B | A higher in | p |", "|---|---:|---:|---:|---:|"]
    for lab, r in result.items():
        L.append(f"| {lab} | {r['a'].mean():.3f} | {r['b'].mean():.3f} | {r['a_better']}/{r['n']} | "
                 f"{r['p']:.2g} |")
    return "\n".join(L) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("a", type=Path, help="output folder of the first reproduce.py run")
    ap.add_argument("b", type=Path, help="output folder of the second reproduce.py run")
    ap.add_argument("--out", type=Path, default=REPO / "benchmarks" / "results" / "SETTINGS_COMPARISON.md",
                    help="Markdown file to write")
    args = ap.parse_args(argv)
    meta_a, fa = load_runs(args.a)
    meta_b, fb = load_runs(args.b)
    if meta_a["map"] != meta_b["map"]:
        raise SystemExit(f"the folders hold different maps: {meta_a['map']} and {meta_b['map']}")
    text = table(compare(fa, fb), meta_a, meta_b)
    from missionplanner.fileio import write_atomic

    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(args.out, text.encode())
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
