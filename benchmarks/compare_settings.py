"""Compare two runs of ``reproduce.py`` made under different planner settings, on one normalisation.

Table 2 normalises each scenario among its own six runs, so two reproductions under different
settings (say the two ANCP readings, ``--set ancp_normalisation=none``) cannot be compared through
their reports. This script pools every front of a scenario from both output folders, normalises by
the ideal and nadir of that pool (reference point 1.1), and compares each run label between the two
folders with a paired Wilcoxon signed-rank test over the scenarios they share.

    python benchmarks/reproduce.py --out /tmp/a
    python benchmarks/reproduce.py --out /tmp/b --set ancp_normalisation=none
    python benchmarks/compare_settings.py /tmp/a /tmp/b

The table goes to stdout and to ``benchmarks/results/SETTINGS_COMPARISON.md`` (``--out``). Only
scenarios with the same start and goal in both folders are compared (``scenarios_MAP.json``), so a
20-scenario run lines up with the first 20 of a 100-scenario one. Below the pooled table, each folder's
own Table 2 and Fig. 8 on those shared scenarios (from its ``results.json``): the effect of a setting
on the hybrid-vs-standard result and on the control-point offsets.

``--overview F1 F2 ...`` instead sets the summaries of several reproductions side by side (Table 2,
the seeds, Fig. 8, Fig. 9), e.g. SF, SF at 300 m, grid mutation and Paris:

    python benchmarks/compare_settings.py --overview benchmarks/results/sf100 benchmarks/results/paris30 \
        --out benchmarks/results/REPRODUCTION.md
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
    if not fronts:  # reproduce.py stores run logs (runs/MAP/runs/*.mcap) since it plans through plan_batch
        sys.path.insert(0, str(REPO / "benchmarks"))
        from repro.runs import stored_fronts

        fronts = stored_fronts(runs)
    if not fronts:
        raise SystemExit(f"{runs}: no stored runs")
    return meta, fronts


def same_pairs(folder_a: Path, folder_b: Path, map_key: str) -> set[str] | None:
    """Names of the scenarios with the same start and goal in both folders (None: a folder has no
    scenario file, so names alone decide)."""
    files = [f / f"scenarios_{map_key}.json" for f in (folder_a, folder_b)]
    if not all(f.is_file() for f in files):
        return None
    sa, sb = ({d["name"]: (tuple(d["start"]), tuple(d["goal"])) for d in json.loads(f.read_text())} for f in files)
    return {n for n in sa.keys() & sb.keys() if np.allclose(sa[n], sb[n], atol=1e-6)}


def compare(a: dict[tuple[str, str], np.ndarray], b: dict[tuple[str, str], np.ndarray],
            shared: set[str] | None = None) -> dict[str, dict[str, Any]]:
    """Per label: HV per shared scenario in A and B on the pooled normalisation, and the test
    (``shared``: only these scenario names)."""
    from scipy.stats import wilcoxon

    from missionplanner import metrics

    scenarios = sorted({s for s, _ in a} & {s for s, _ in b} & (shared if shared is not None else {s for s, _ in a}))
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


def within(analysis: dict[str, Any], names: Sequence[str]) -> dict[str, Any]:
    """A folder's own Table 2 and Fig. 8 means over ``names`` (its ``results.json`` analysis):
    label → mean normalised HV, algorithm → hybrid-vs-standard Mann–Whitney p (two-sided), offset →
    (mean normalised HV, scenarios scoring above n_p + 0, scenarios)."""
    from scipy.stats import mannwhitneyu

    per = {k: v for k, v in analysis.get("per_scenario", {}).items() if k in names and v.get("best") is not None}
    labels = sorted({lab for v in per.values() for lab in v["runs"]})
    hv = {lab: [_num(per[k]["runs"][lab]["hv_norm"]) for k in per if lab in per[k]["runs"]] for lab in labels}
    out: dict[str, Any] = {"n": len(per), "table2": {lab: float(np.nanmean(v)) if len(v) else np.nan
                                                     for lab, v in hv.items()}, "p": {}, "fig8": {}}
    for lab in labels:
        if f"H-{lab}" in hv and hv[lab] and len(set(hv[lab] + hv[f"H-{lab}"])) > 1:
            out["p"][lab] = float(mannwhitneyu(np.nan_to_num(hv[f"H-{lab}"], nan=-1.0),
                                               np.nan_to_num(hv[lab], nan=-1.0)).pvalue)
    f8 = {k: v["hv_norm"] for k, v in analysis.get("fig8_scenarios", {}).items() if k in names}
    for d in sorted({int(d) for v in f8.values() for d in v}):
        rows = [v for v in f8.values() if str(d) in v and "0" in v]
        vals = [_num(v[str(d)]) for v in rows]
        out["fig8"][d] = (float(np.nanmean(vals)) if vals else np.nan,
                          sum(_num(v[str(d)]) > _num(v["0"]) for v in rows), len(rows))
    return out


def _num(x: Any) -> float:
    return np.nan if x is None else float(x)


def within_table(wa: dict[str, Any], wb: dict[str, Any]) -> str:
    """Markdown: Table 2 and Fig. 8 of A and B, each on its own normalisation, shared scenarios."""
    L = [f"\n## Each folder on its own, the same {wa['n']} scenarios\n",
         "Normalised HV as each folder's report computes it (per scenario among its own runs), over the "
         "scenarios both folders hold; p: hybrid vs standard, Mann–Whitney two-sided, inside the folder.\n",
         "| run | A | B |", "|---|---:|---:|"]
    for lab in sorted(set(wa["table2"]) | set(wb["table2"])):
        L.append(f"| {lab} | {wa['table2'].get(lab, np.nan):.2f} | {wb['table2'].get(lab, np.nan):.2f} |")
    for lab in sorted(set(wa["p"]) | set(wb["p"])):
        L.append(f"| p H-{lab} vs {lab} | {wa['p'].get(lab, np.nan):.2g} | {wb['p'].get(lab, np.nan):.2g} |")
    if wa["fig8"] or wb["fig8"]:
        L += ["\nFig. 8 (H-NSGA-III, n_p − n_p(ANCP); mean normalised HV, and scenarios above n_p + 0):\n",
              "| offset | A | B |", "|---:|---:|---:|"]
        for d in sorted(set(wa["fig8"]) | set(wb["fig8"])):
            cells = []
            for w in (wa, wb):
                m, wins, n = w["fig8"].get(d, (np.nan, 0, 0))
                cells.append(f"{m:.2f}" + ("" if d == 0 else f" ({wins}/{n})"))
            L.append(f"| {d:+d} | {cells[0]} | {cells[1]} |")
    return "\n".join(L) + "\n"


def overview(folders: Sequence[Path]) -> str:
    """Markdown: the summaries of several reproduction folders side by side."""
    metas, analyses = [], []
    for f in folders:
        res = f / "results.json"
        if not res.is_file():
            raise SystemExit(f"{f}: no results.json (run benchmarks/reproduce.py --out {f} first)")
        d = json.loads(res.read_text())
        metas.append(d["meta"])
        analyses.append(d["analysis"])
    names = [f.name for f in folders]
    L = ["# Reproduction overview\n",
         "Each column is one `benchmarks/reproduce.py` output folder; every number is from its stored runs "
         "(its SUMMARY.md has the details). Normalised HV μ per scenario among that folder's runs; p: "
         "hybrid vs standard, Mann–Whitney two-sided (one-sided, hybrid better, in brackets).\n",
         "| | " + " | ".join(names) + " |", "|---|" + "---:|" * len(names)]

    def row(title: str, cells: Sequence[str]) -> None:
        L.append(f"| {title} | " + " | ".join(cells) + " |")

    row("map", [m["map"] for m in metas])
    row("commit / planner hash", [f"`{m.get('commit', '?')}` / `{m.get('code', '?')}`" for m in metas])
    row("settings", [", ".join(f"{k}={v}" for k, v in (m.get("overrides") or {}).items()) or "defaults"
                     for m in metas])
    row("state", ["complete" if m.get("complete") else "PARTIAL" for m in metas])
    row("scenarios used", [str(len(a.get("usable", []))) for a in analyses])
    row("distance min / median / max, m", [
        "/".join(f"{q[i]:.0f}" for i in (0, 2, 4)) if (q := a.get("distance_quartiles")) else "n/a" for a in analyses])
    row("ANCP n_p min / median / max", [
        "/".join(f"{q[i]:g}" for i in (0, 2, 4)) if (q := a.get("n_p_quartiles")) else "n/a" for a in analyses])
    for lab in ("H-NSGA-III", "NSGA-III", "H-RVEA", "RVEA", "H-SMS-EMOA", "SMS-EMOA"):
        row(lab, [f"{100 * _num(a['table2'][lab]['hv_norm'][0]):.0f} %" if lab in a.get("table2", {}) else "n/a"
                  for a in analyses])
    for alg in ("NSGA-III", "RVEA", "SMS-EMOA"):
        cells = []
        for a in analyses:
            t = a.get("tests", {}).get(alg, {})
            p, p1 = _num(t.get("hv_norm", {}).get("p")), _num(t.get("hv_norm_1s", {}).get("p"))
            cells.append(f"{p:.2g} ({p1:.2g})")
        row(f"p H-{alg} vs {alg}", cells)
    row("fitted seeds feasible", [
        f"{sum(a.get('seeds_feasible', {}).values())}/{sum(a.get('n_seeds', {}).values())}" for a in analyses])
    for d in ("-10", "-5", "0", "5", "10"):
        row(f"Fig. 8 n_p{int(d):+d}", [f"{_num(a['fig8'][d][0]):.2f}" if d in a.get("fig8", {}) else "n/a"
                                       for a in analyses])
    row("Fig. 9 with / without niching", [
        f"{_num(a['fig9']['final_on'][0]):.2f} / {_num(a['fig9']['final_off'][0]):.2f}" if a.get("fig9") else "n/a"
        for a in analyses])
    row("hybrids still niched at the end", [
        ", ".join(f"{k[2:]} {v}" for k, v in a.get("ended_niched", {}).items()) for a in analyses])
    return "\n".join(L) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("folders", type=Path, nargs="+", metavar="FOLDER",
                    help="two output folders of reproduce.py (A B), or with --overview any number")
    ap.add_argument("--overview", action="store_true", help="the folders' summaries side by side")
    ap.add_argument("--out", type=Path, default=None,
                    help="Markdown file to write (default benchmarks/results/SETTINGS_COMPARISON.md, "
                         "with --overview benchmarks/results/REPRODUCTION.md)")
    args = ap.parse_args(argv)
    from missionplanner.fileio import write_atomic

    results = REPO / "benchmarks" / "results"
    if args.overview:
        text = overview(args.folders)
        args.out = args.out or results / "REPRODUCTION.md"
    else:
        if len(args.folders) != 2:
            ap.error("give two folders A B (or --overview)")
        args.out = args.out or results / "SETTINGS_COMPARISON.md"
        (fa_dir, fb_dir) = args.folders
        meta_a, fa = load_runs(fa_dir)
        meta_b, fb = load_runs(fb_dir)
        if meta_a["map"] != meta_b["map"]:
            raise SystemExit(f"the folders hold different maps: {meta_a['map']} and {meta_b['map']}")
        shared = same_pairs(fa_dir, fb_dir, meta_a["map"])
        text = table(compare(fa, fb, shared), meta_a, meta_b)
        ja, jb = (json.loads((f / "results.json").read_text()).get("analysis", {}) for f in (fa_dir, fb_dir))
        names = sorted(set(ja.get("per_scenario", {})) & set(jb.get("per_scenario", {}))
                       & (shared if shared is not None else set(ja.get("per_scenario", {}))))
        if names:
            text += within_table(within(ja, names), within(jb, names))

    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(args.out, text.encode())
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
