"""The report: PNG plots, REPORT.md, SUMMARY.md and the acceptance checks."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from missionplanner.fileio import save_figure
from missionplanner.objectives import OBJECTIVES

from .pairs import PARIS_DIR, REPO, Scenario
from .paper import (
    ALGORITHMS,
    ANCP_OFFSETS,
    PAPER_FIG8,
    PAPER_FIG9,
    PAPER_TABLE2,
    PAPER_TABLE3,
    SOLVERS,
    TABLE3_ORDER,
)
from .stats import mean_sd


def plots(a: dict[str, Any], out: Path) -> dict[str, Path]:
    """The PNGs of the report (written to temp names, then renamed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files: dict[str, Path] = {}

    def save(fig: Any, name: str) -> None:
        path = out / name
        fig.tight_layout()
        files[name] = save_figure(fig, path)

    colours = {"H": "#1f77b4", "S": "#d62728"}
    fig, ax = plt.subplots(figsize=(7.5, 4))
    data = [np.nan_to_num(a["table2"][n]["values"]["hv_norm"], nan=0.0) for n in SOLVERS]
    bp = ax.boxplot(data, patch_artist=True, widths=0.6, showfliers=False)  # every point is drawn below
    ax.set_xticks(range(1, len(SOLVERS) + 1), SOLVERS, rotation=15)
    for patch, n in zip(bp["boxes"], SOLVERS, strict=True):
        patch.set_facecolor(colours["H" if n.startswith("H-") else "S"])
        patch.set_alpha(0.6)
    for i, d in enumerate(data, start=1):
        ax.plot(np.full(len(d), i) + np.linspace(-0.12, 0.12, len(d)), d, "k.", ms=4)
    ax.set_ylabel("normalised HV (per scenario)")
    ax.set_title(f"Table 2: final HV, {len(a['usable'])} scenarios")
    ax.set_ylim(-0.05, 1.05)
    save(fig, "hv_boxplot.png")

    fig, ax = plt.subplots(figsize=(6, 4))
    xs = sorted(d for d, v in a["fig8"].items() if v[2])
    mu = [a["fig8"][d][0] for d in xs]
    sd = [a["fig8"][d][1] for d in xs]
    ax.errorbar(xs, mu, yerr=sd, fmt="o-", capsize=4)
    for d in xs:
        vals = a["fig8_values"][d]
        ax.plot(np.full(len(vals), d) + np.linspace(-0.4, 0.4, len(vals)), vals, "k.", ms=3, alpha=0.5)
    ax.set_xlabel("n_p − n_p(ANCP)")
    ax.set_ylabel("normalised HV (H-NSGA-III)")
    ax.set_title("Fig. 8: number of control points")
    ax.set_ylim(-0.05, 1.05)
    save(fig, "ancp_hv.png")

    grid = np.asarray(a["grid"])
    fig, ax = plt.subplots(figsize=(6.5, 4))
    for k, label, c in (("on", "H-NSGA-III with niching", "#1f77b4"), ("off", "without niching", "#ff7f0e")):
        if a["fig9_curves"][k]:
            m, s = np.asarray(a["fig9_curves"][k]), np.asarray(a["fig9_sd"][k])
            ax.plot(grid, m, label=label, color=c)
            ax.fill_between(grid, np.clip(m - s, 0, 1), np.clip(m + s, 0, 1), color=c, alpha=0.15)
    for k, c in (("first_on", "#1f77b4"), ("first_off", "#ff7f0e")):
        v = a["fig9"][k][0]
        if not math.isnan(v):
            ax.axvline(v, color=c, ls=":", lw=1)
    ax.set_xlabel("evaluations")
    ax.set_ylabel("mean normalised HV")
    ax.set_title("Fig. 9: niching (dotted: mean first feasible population)")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="lower right")
    ax.set_ylim(-0.05, 1.05)
    save(fig, "niching_convergence.png")

    fig, ax = plt.subplots(figsize=(6.5, 4))
    for n in SOLVERS:
        if a["fig6"][n]:
            ax.plot(grid, a["fig6"][n], label=n, ls="-" if n.startswith("H-") else "--")
    ax.set_xlabel("evaluations")
    ax.set_ylabel("mean normalised HV")
    ax.set_title("Fig. 6: hybrid vs standard over the run")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8, ncol=2)
    ax.set_ylim(-0.05, 1.05)
    save(fig, "convergence.png")
    return files


def _f(x: float | None, nd: int = 3) -> str:
    """A number with ``nd`` decimals, "n/a" for None/NaN, never "-0"."""
    if x is None or math.isnan(float(x)):
        return "n/a"
    v = round(float(x), nd)
    return f"{(v if v != 0 else 0.0):.{nd}f}"


def _pct(x: float) -> str:
    return "n/a" if math.isnan(x) else f"{100 * x:.0f} %"


def _p(p: float) -> str:
    return "n/a" if math.isnan(p) else (f"{p:.1e}" if p < 1e-3 else f"{p:.3f}")


def checks(a: dict[str, Any]) -> list[tuple[str, bool | None, str]]:
    """The issue's acceptance criteria: (what, passed, evidence); None = not measurable."""
    out: list[tuple[str, bool | None, str]] = []
    t2, tests = a["table2"], a["tests"]
    for _, label in ALGORITHMS:
        h, s = t2[f"H-{label}"]["hv_norm"][0], t2[label]["hv_norm"][0]
        p = tests[label]["hv_norm"]["p"]
        ok = None if math.isnan(p) else bool(h > s and p < 0.05)
        out.append((f"H-{label} beats {label} (normalised HV, Mann–Whitney p < 0.05)", ok,
                    f"{_f(h, 2)} vs {_f(s, 2)}, p = {_p(p)}"))
    n_ok, n_all = sum(a.get("seeds_feasible", {}).values()), sum(a.get("n_seeds", {}).values())
    if n_all:
        out.append(("fitted seeds feasible before evolution (issue 19: expected ≥ 75 %)",
                    bool(n_ok >= 0.75 * n_all), f"{n_ok}/{n_all} ({100 * n_ok / n_all:.0f} %)"))
    f8 = a["fig8"]
    for d in ANCP_OFFSETS:
        if f8[d][2]:
            ok = bool(f8[0][0] > f8[d][0])
            out.append((f"ANCP n_p beats n_p{d:+d} (paper: lower HV off the ANCP count)", ok,
                        f"{_f(f8[0][0], 2)} vs {_f(f8[d][0], 2)} (n = {f8[d][2]})"))
        else:
            out.append((f"ANCP n_p beats n_p{d:+d}", None, "no finished run (or the count is below the minimum)"))
    f9 = a["fig9"]
    if f9["final_on"][2]:
        p9 = f9.get("test", {}).get("p", math.nan)
        out.append(("niching ends with higher normalised HV (paper: +0.19; sign checked)",
                    bool(f9["final_on"][0] > f9["final_off"][0]),
                    f"{_f(f9['final_on'][0], 2)} vs {_f(f9['final_off'][0], 2)}, p = {_p(p9)}"
                    + (" — not significant" if not math.isnan(p9) and p9 >= 0.05 else "")))
        fo, ff = f9["first_gen_on"][0], f9["first_gen_off"][0]
        out.append(("niching reaches a feasible population no later (generations; paper: 2300 evaluations "
                    "fewer to the same HV)",
                    None if math.isnan(fo) or math.isnan(ff) else bool(fo <= ff),
                    f"generation {_f(fo, 1)} vs {_f(ff, 1)} ({_f(f9['first_on'][0], 0)} vs "
                    f"{_f(f9['first_off'][0], 0)} evaluations); evaluations saved to the same HV "
                    f"{_f(f9.get('saved_mean_curve', math.nan), 0)}"))
    return out


def discussion(a: dict[str, Any]) -> list[str]:
    """Evidence-backed notes on every result that departs from the paper (generated from the numbers,
    so a re-run states what it measured, not what an earlier run found)."""
    L: list[str] = []
    if not a["usable"]:  # a --report-only before any scenario finished: nothing to explain yet
        return ["- No scenario has all its Table 2 runs yet."]
    t2 = a["table2"]
    for _, label in ALGORITHMS:
        h, st = t2[f"H-{label}"], t2[label]
        ph, ps = PAPER_TABLE2[f"H-{label}"][0], PAPER_TABLE2[label][0]
        if abs(h["hv_norm"][0] - ph) > 0.1 or abs(st["hv_norm"][0] - ps) > 0.1:
            note = (f"- **Table 2, {label}**: H-{label} {_pct(h['hv_norm'][0])} / {label} {_pct(st['hv_norm'][0])} "
                    f"against the paper's {ph:.0%} / {ps:.0%}.")
            fp = a["final_pop"][f"H-{label}"][0]
            archived = a.get("settings", {}).get("pareto_archive", False)
            if label == "RVEA" and not math.isnan(fp) and fp < 50 and not archived:
                note += (f" pymoo's RVEA ends with about {fp:.0f} members (one per occupied reference vector, "
                         f"NSGA-III/SMS-EMOA keep 100), so its front holds few paths and a smaller HV than the "
                         f"other hybrids on the shared normalisation; the paper's H-RVEA is also its weakest hybrid.")
                curve = a["fig6"].get(f"H-{label}") or []
                if len(curve) > 1 and curve[-1] < curve[0]:
                    note += (f" Its mean normalised HV even falls during the run ({curve[0]:.2f} after the first "
                             f"generation, {curve[-1]:.2f} at the end, Fig. 6 analogue): the planner returns the "
                             f"final population's front, and RVEA's survival drops non-dominated paths that an "
                             f"archive would keep.")
            never = sum(math.isnan(x) for x in a["first_feasible"][label])
            if never:
                lh = list(a["line_heights"].values())
                zf = a["min_flight_height"]
                note += (f" {label} (straight-line start) found no feasible path in {never} of "
                         f"{len(a['first_feasible'][label])} scenarios within the budget (HV 0 there).")
                if lh:
                    note += (f" The straight line runs at the minimum flight height {zf:g} m, and in "
                             f"{sum(h > zf for h in lh)} of {len(lh)} scenarios a building under it is taller "
                             f"(tallest {max(lh):.0f} m, median {np.median(lh):.0f} m); its copies start within "
                             f"σ = {a['spread']:g} m of it, and where a feasible path appeared at all it took "
                             f"{_f(mean_sd(a['first_feasible'][label])[0], 0)} evaluations on average.")
            L.append(note)
    lh = list(a.get("line_heights", {}).values())
    zf = a.get("min_flight_height", 50.0)
    lost = [label for _, label in ALGORITHMS
            if not t2[f"H-{label}"]["hv_norm"][0] > t2[label]["hv_norm"][0]
            or not a["tests"][label]["hv_norm"]["p"] < 0.05]
    if lost:
        ev = a["table2_evidence"][lost[0]]
        sv = ev["seed_vs_standard"]
        clear = sum(h <= zf for h in lh)
        txt = (f"- **Table 2, hybrid not significantly better ({', '.join(lost)})**: ")
        if lh and clear:
            txt += (f"in {clear} of {len(lh)} scenarios every building under the straight start–goal line is "
                    f"lower than the minimum flight height {zf:g} m (median tallest {np.median(lh):.0f} m), so the "
                    f"standard runs start feasible and next to the shortest path. ")
        if lh and clear < len(lh):
            ff = mean_sd(a["first_feasible"][lost[0]])[0]
            txt += (f"{'Elsewhere the' if clear else 'Every'} straight start–goal line crosses a building taller than "
                    f"the minimum flight height {zf:g} m (median tallest {np.median(lh):.0f} m), yet the "
                    f"straight-line {lost[0]} runs find a feasible path after {_f(ff, 0)} evaluations on average "
                    f"and then converge: with ANCP's {min(a['n_p'].values())}…{max(a['n_p'].values())} control "
                    f"points the search space is small enough for that. ")
        if a.get("settings", {}).get("ancp_normalisation") == "length" and a.get("map") == "sf_downtown":
            txt += ("Under eq. 13 as printed (`--set ancp_normalisation=none`, n_p about 2.5 × larger) the hybrid "
                    "won clearly on the 10 default scenarios, but because the standard runs then fail, not "
                    "because the hybrid gets better (every solver, the hybrids included, scores higher with the "
                    "per-metre reading on a shared normalisation): `benchmarks/compare_settings.py` puts both "
                    "benchmarks on one normalisation (`SETTINGS_COMPARISON.md`). ")
        if sv is not None:
            worse = [o for o, v in zip(OBJECTIVES, sv, strict=True) if v > 1]
            txt += ("The Dijkstra seeds are not the extreme points the paper relies on for every objective: each "
                    f"seed's own objective relative to the best value of the {lost[0]} straight-line front is "
                    + ", ".join(f"{o} {v:.2f}" for o, v in zip(OBJECTIVES, sv, strict=True))
                    + f" (median of {ev['n']} scenarios; > 1 = the straight-line run found a better value"
                    + (f", here {', '.join(worse)}" if worse else "") + "). ")
            if "energy" in worse:
                txt += ("A 10 m-grid path is longer than the straight line it approximates (grid metrication), "
                        "which the smoothing and the NURBS fit do not fully remove, so when the straight line is "
                        "feasible it beats the energy seed. ")
            if "radio" in worse and a.get("map_spread", {}).get("radio", 10) < 1.5:
                txt += ("The radio map has almost no contrast (95th/5th percentile "
                        f"{a['map_spread']['radio']:.2f}), so radio too is minimised by the shortest path. ")
        dm = ev["hybrid_dominated"]
        if dm[2]:
            txt += (f"On average {100 * dm[0]:.0f} % of the H-{lost[0]} front is dominated by the {lost[0]} front.")
        L.append(txt)
    f8, ev = a["fig8"], a.get("fig8_evidence", {})
    worse_low = [d for d in ANCP_OFFSETS if d < 0 and f8[d][2] and f8[d][0] >= f8[0][0]]
    if worse_low and ev:
        nps = list(a["n_p"].values())
        e0, em = ev[0], ev[min(worse_low)]
        L.append(
            f"- **Fig. 8, fewer control points**: n_p{min(worse_low):+d} scores {_f(f8[min(worse_low)][0], 2)} against "
            f"{_f(f8[0][0], 2)} at ANCP's count, the paper's sign reversed. The paper's mechanism is present at the "
            f"start: with fewer points the NURBS fit loses seed quality (seed objective ratio "
            f"{_f(em['seed_ratio'][0], 3)}) and the initial population's HV is {_f(em['gen0'][0], 3)} against "
            f"{_f(e0['gen0'][0], 3)}. But ANCP here picks n_p = {min(nps)}…{max(nps)} ("
            + ("eq. 13 with τ = 7 is a sum over all seed nodes, so long seeds need many points: Spearman "
               f"ρ(n_p, start–goal distance) = {_f(a['np_distance_corr'], 2)}; above the paper's whole scanned "
               "range 5…30"
               if a.get("settings", {}).get("ancp_normalisation") == "none" else
               "eq. 13 per metre of path, as VIAS; within the paper's scanned range 5…30, Spearman "
               f"ρ(n_p, start–goal distance) = {_f(a['np_distance_corr'], 2)}")
            + f"), i.e. {_f(e0['n_var'][0], 0)} decision variables against {_f(em['n_var'][0], 0)}; within 5000 evaluations "
            f"the smaller vector converges further (final-generation HV {_f(em['end'][0], 3)} against "
            f"{_f(e0['end'][0], 3)}). The paper's other side holds: more points than ANCP's count lose HV.")
        fr = a.get("fig8_readings", {})
        row = fr.get("per_offset", {}).get(min(worse_low))
        if row and row["n"]:
            n = row["n"]
            cps = fr["checkpoints"]
            thirds = {k: v for k, v in fr.get("by_stratum", {}).items() if "third" in k and v["n"]}
            L.append(
                f"- **Fig. 8, is it the normalisation, the lengths or the budget?** n_p{min(worse_low):+d} scores above "
                f"ANCP's count in {row['shared_wins']} of {n} scenarios on the figure's shared normalisation, in "
                f"{row['raw_wins']} of {n} on the same ideal/nadir without the best/worst scaling (median HV ratio "
                f"{_f(row['raw_ratio'], 3)}) and in {row['pair_wins']} of {n} when only those two fronts set the "
                f"normalisation (median ratio {_f(row['pair_ratio'], 3)}, Wilcoxon p = {_p(row['pair_p'])}); "
                "at equal evaluations its population is ahead in "
                + ", ".join(f"{row['at'][c]} of {n} at {c}" for c in cps)
                + f" (both spend {_f(row['evaluations'][0], 0)} evaluations)."
                + (" By length: " + "; ".join(
                    f"{k} (n_p median {v['n_p'][2]:g}) {_f(v[min(worse_low)][0], 2)} against {_f(v[0][0], 2)}"
                    for k, v in thirds.items() if v["n_p"]) + "." if thirds else ""))
    f9 = a["fig9"]
    if f9["final_on"][2]:
        merged = f9["merged"]
        p9 = f9.get("test", {}).get("p", math.nan)
        weak = f9["final_on"][0] <= f9["final_off"][0] or math.isnan(p9) or p9 >= 0.05
        n_ok, n_all = sum(a["seeds_feasible"].values()), sum(a["n_seeds"].values())
        mv = f9.get("merged_values", [])
        if weak and n_all and n_ok < 0.75 * n_all:
            per = a["fig9_scenarios"].values()
            off_better = sum(1 for v in per if v["final_off"] > v["final_on"] + 1e-9)
            L.append(
                f"- **Fig. 9, niching**: with niching {_f(f9['final_on'][0], 2)} vs {_f(f9['final_off'][0], 2)} without "
                f"(p = {_p(p9)}), against the paper's +0.19. The paper's premise is present: after the NURBS fit "
                f"only {n_ok} of {n_all} seeds are feasible on the EA maps. But the niches need "
                f"{_f(merged[0], 0)} evaluations on average to all hold a feasible path (at most "
                f"{max(mv) if mv else 'n/a'}), and in {f9['still_niched']} of {len(a['fig9_scenarios'])} scenarios "
                f"one niche never gets there within the budget (the paper's warning: the run stays "
                f"{len(OBJECTIVES)} single-objective searches). Without niches all seeds' copies share one "
                f"population from the start, so the evaluations go to the whole front instead of to repairing "
                f"single seeds, and the run ends higher in {off_better} of {len(a['fig9_scenarios'])} scenarios.")
        elif merged[2] and weak:
            first = sum(v <= 100 for v in mv)
            L.append(
                f"- **Fig. 9, niching**: with niching {_f(f9['final_on'][0], 2)} vs {_f(f9['final_off'][0], 2)} without "
                f"(p = {_p(p9)}), against the paper's +0.19: no measurable effect. The niches merged after "
                f"{_f(merged[0], 0)} evaluations on average (at most {max(mv) if mv else 'n/a'}; {first} of "
                f"{len(mv)} runs right after the initial population): "
                f"{sum(a['seeds_feasible'].values())} of {sum(a['n_seeds'].values())} seeds are feasible on the EA "
                f"maps already and the perturbed copies of the others soon are, so niching ends before it can "
                f"protect anything and both runs evolve almost the same population (identical final fronts in "
                f"{f9['identical']} of {len(a['fig9_scenarios'])} scenarios; in the others the first generation "
                f"holds the same paths, reordered by the niches' survival, which changes the random mating). "
                f"The paper's premise — seeds that violate constraints in the second stage and are lost without "
                f"niching — rarely arises on these maps.")
    t3 = a.get("table3", {})
    if t3:
        radio_col = [t3[r]["median"][OBJECTIVES.index("radio")] for r in ("risk", "energy", "noise") if r in t3]
        if radio_col and max(radio_col) < 50:
            spread = a.get("map_spread", {})
            ev = ("" if not spread else " Between the minimum flight height and 150 m the shifted maps span a "
                  "95th/5th-percentile ratio of " + ", ".join(f"{k} {v:.1f}" for k, v in spread.items()) + ".")
            L.append(
                f"- **Table 3, radio**: the other extremes deviate only {max(radio_col):.0f} % at most in radio "
                f"(paper 204–349 %): the radio objective hardly differs between paths.{ev}" + (
                    " On the SF extract the radio map comes from six OSM communication masts that all stand "
                    "0.8–1.5 km south of the box (no OpenCelliD data), so it is a gentle gradient without strong "
                    "minima." if a.get("map") == "sf_downtown" else
                    " The map's radio towers give it little contrast inside the box."))
    if not L:
        L.append("- No result departs from the paper by more than the tolerances checked here.")
    return L


def report(a: dict[str, Any], *, scenarios: Sequence[Scenario], meta: dict[str, Any], files: dict[str, Path]
           ) -> tuple[str, str]:
    """REPORT.md and SUMMARY.md texts."""
    n_use = len(a["usable"])
    quick = meta["quick"] or n_use < 5
    L: list[str] = []
    L.append(f"# Reproducing Hohmann et al. 2023, section V — {meta['map']}\n")
    state = "complete" if meta["complete"] else "**PARTIAL** (not every run finished; see the run counts)"
    L.append(f"Generated {meta['date']} by `benchmarks/reproduce.py` at commit `{meta['commit']}`; run state: "
             f"{state}.\n")
    reused = (f" ({meta['stored']} of the runs were reused from the store, so this is not the time of a "
              f"full run; run with `--fresh` to measure one)" if meta["stored"] else "")
    last = meta.get("last_full_run")
    if meta["stored"] and last:
        reused += (f"; the last run of all {last['expected']} runs in one invocation took "
                   f"**{last['wall'] / 60:.1f} min** with {last['workers']} workers ({last['date']}, commit "
                   f"`{last['commit']}`, `{last['command']}`)")
    L.append(f"Command: `{meta['command']}`  \nWall time of this invocation: **{meta['wall'] / 60:.1f} min** "
             f"with {meta['workers']} worker process(es) on {meta['machine']}{reused}. "
             f"{blas_line(meta.get('blas') or {})}\n")
    if quick:
        L.append(f"> **{n_use} scenario(s) only: far too few for significance** (with 2 scenarios per group "
                 "the exact two-sided Mann–Whitney p cannot go below 0.33; with ties scipy's normal "
                 "approximation reports about 0.2). Use the default 10 or more.\n")
    L.append("## Setup\n")
    L.append(f"- Map: {meta['source']} (box {meta['box']}), maps from the cache `{meta['cache']}`.")
    L.append(f"- {len(scenarios)} scenarios ({meta['scenario_origin']}); the paper used 100 on a 2 × 2 km "
             "San Francisco box.")
    L.append(f"- Every run: {meta['evaluations']} evaluations, population 100, the settings table's operators; "
             "planner random seed = 1000 × `--seed` + scenario index, the same for all runs of a scenario.")
    used = a["settings"]
    L.append("- Planner settings: the defaults of `missionplanner.settings`"
             + (" with " + ", ".join(f"`{k}={v!r}`" for k, v in meta["overrides"].items())
                if meta.get("overrides") else "")
             + f"; ANCP error `ancp_normalisation={used['ancp_normalisation']!r}` "
             + ("(eq. 13 in m² divided by the seed's length in m, as the authors' VIAS code; τ = "
                f"{used['ancp_tau']:g} m²/m)" if used["ancp_normalisation"] == "length" else
                f"(eq. 13 as printed: a sum over the seed's nodes in Dijkstra cells², τ = {used['ancp_tau']:g})")
             + ".")
    L.append("- Fronts: the planner's Pareto set, "
             + ("every feasible non-dominated path evaluated during the run (`pareto_archive`)"
                if used["pareto_archive"] else "the feasible non-dominated members of the final population")
             + ". A run with no feasible member has an empty "
             "front: HV 0 (normalised 0 unless every run is empty), GD/IGD undefined — left out of the means "
             "(the *infeasible* column counts them) and ranked worst in the Mann–Whitney tests.")
    L.append("- HV: objectives normalised by the ideal and nadir of the union of the compared fronts, "
             "reference point 1.1 in each objective (pymoo/moocore), scaled to the worst (0) and best (1) run "
             "of the scenario. GD/IGD: pymoo, on the same normalisation, reference set = the front with the "
             "highest HV (so that front scores 0).")
    L.append("- Mann–Whitney U: `scipy.stats.mannwhitneyu`, two-sided (the p in the checks), hybrid vs "
             "standard per algorithm over scenarios; the one-sided p (alternative: the hybrid is better) is "
             "given beside it in the summary and the strata.")
    if meta.get("requested_bbox") or meta.get("towers"):
        L.append(f"- Box requested with `--bbox` W,S,E,N {meta.get('requested_bbox')}; radio towers from "
                 f"`{meta.get('towers') or 'the map file'}`; minimum flight height {a['min_flight_height']:g} m.")
    L.append("")
    L.append("### Scenarios\n")
    L.append("| name | start lat, lon | goal lat, lon | distance (m) | clearance (m) | ANCP n_p | "
             "tallest under the straight line (m) |")
    L.append("|---|---|---|---:|---:|---:|---:|")
    for s in scenarios:
        L.append(f"| {s.name} | {s.start_geodetic[0]:.5f}, {s.start_geodetic[1]:.5f} | "
                 f"{s.goal_geodetic[0]:.5f}, {s.goal_geodetic[1]:.5f} | {s.distance:.0f} | "
                 f"{s.clearance[0]:.0f} / {s.clearance[1]:.0f} | {a['n_p'].get(s.name, 'n/a')} | "
                 f"{_f(a['line_heights'].get(s.name, math.nan), 0)} |")
    L.append("")

    L.append("## Acceptance checks\n")
    L.append("| check | result | evidence |")
    L.append("|---|---|---|")
    for what, ok, ev in checks(a):
        L.append(f"| {what} | {'n/a' if ok is None else ('PASS' if ok else '**FAIL**')} | {ev} |")
    L.append("")

    L.append(f"## Table 2 — hybrid vs standard ({n_use} scenarios)\n")
    L.append("| optimizer | norm. HV μ ± σ | paper | GD μ ± σ | paper | IGD μ ± σ | paper | infeasible | "
             "first feasible (evals, mean; never) | wall s/run |")
    L.append("|---|---|---|---|---|---|---|---:|---:|---:|")
    for n in SOLVERS:
        t = a["table2"][n]
        pp = PAPER_TABLE2[n]
        L.append(f"| {n} | {_pct(t['hv_norm'][0])} ± {_f(t['hv_norm'][1], 2)} | {pp[0]:.0%} ± {pp[1]:.2f} | "
                 f"{_f(t['gd'][0])} ± {_f(t['gd'][1])} | {pp[2]:.3f} ± {pp[3]:.2f} | "
                 f"{_f(t['igd'][0])} ± {_f(t['igd'][1])} | {pp[4]:.3f} ± {pp[5]:.2f} | {t['infeasible']}/{n_use} | "
                 f"{_f(mean_sd(a['first_feasible'][n])[0], 0)}; "
                 f"{sum(math.isnan(x) for x in a['first_feasible'][n])} | {_f(t['wall'][0], 1)} |")
    L.append("\nFinal population size (mean; NSGA-III and SMS-EMOA keep 100, pymoo's RVEA keeps at most one "
             "member per reference vector): " + ", ".join(
        f"{n} {_f(a['final_pop'][n][0], 0)}" for n in SOLVERS) + ".")
    if a.get("strata"):
        L.append("\nBy stratum (normalised HV μ on each scenario's Table 2 normalisation; p: hybrid vs "
                 "standard, Mann–Whitney, two-sided / one-sided hybrid better):\n")
        L.extend(strata_table(a["strata"]))
    if a.get("distance_quartiles"):
        q = a["distance_quartiles"]
        L.append("\nScenario distances (min / quartiles / max): " + " / ".join(f"{v:.0f}" for v in q) + " m.")
    if a.get("n_p_quartiles"):
        q = a["n_p_quartiles"]
        L.append("ANCP n_p (min / quartiles / max): " + " / ".join(f"{v:g}" for v in q) + ".")
    if a.get("ended_niched"):
        L.append("Hybrid runs that ended still niched: " + ", ".join(
            f"{n} {k}" for n, k in a["ended_niched"].items()) + ".")
    L.append("\nMann–Whitney U (two-sided; the paper reports p < 0.05 for all three metrics):\n")
    L.append("| pair | HV U | HV p | GD p | IGD p |")
    L.append("|---|---:|---:|---:|---:|")
    for _, label in ALGORITHMS:
        t = a["tests"][label]
        L.append(f"| H-{label} vs {label} | {_f(t['hv_norm']['U'], 1)} | {_p(t['hv_norm']['p'])} | "
                 f"{_p(t['gd']['p'])} | {_p(t['igd']['p'])} |")
    L.append("\nFeasible members in the final front per scenario (0 = no feasible path after the budget):\n")
    L.append("| run | " + " | ".join(s.name for s in scenarios) + " |")
    L.append("|---|" + "---:|" * len(scenarios))
    for n, v in a["feasible_counts"].items():
        L.append(f"| {n} | " + " | ".join("err" if x is None else str(x) for x in v) + " |")
    L.append("")
    if "hv_boxplot.png" in files:
        L.append("![HV box plots](hv_boxplot.png)\n")
    if "convergence.png" in files:
        L.append("Fig. 6 analogue (per scenario, HV of each generation's feasible front on the scenario's "
                 "Table 2 normalisation, scaled to the worst/best generation of all six runs):\n")
        L.append("![convergence](convergence.png)\n")

    L.append("## Fig. 8 — adaptive number of control points (H-NSGA-III)\n")
    L.append(f"Paper: {PAPER_FIG8}. Ours (HV normalised per scenario among its n_p runs):\n")
    L.append("ANCP counts per scenario: " + ", ".join(
        f"{k} {v}{'' if a['ancp_reached'].get(k, True) else ' (τ not reached)'}" for k, v in a["n_p"].items())
        + " (the paper's runs span n_p = 5…30).\n")
    L.append("| n_p − n_p(ANCP) | mean norm. HV | σ | scenarios | change vs 0 |")
    L.append("|---:|---:|---:|---:|---:|")
    base = a["fig8"][0][0]
    for d in sorted(a["fig8"]):
        m, sd, k = a["fig8"][d]
        ch = "—" if d == 0 or math.isnan(m) or not base else f"{100 * (m - base) / base:+.1f} %"
        L.append(f"| {d:+d} | {_f(m, 3)} | {_f(sd, 2)} | {k} | {ch} |")
    L.append("\nWhy (evidence from the same runs): HV of the *initial* population and of the last generation "
             "on the scenario's Fig. 8 normalisation (scaled over all generations of its n_p runs), the seeds' own "
             "objective after the NURBS fit relative to the fit at ANCP's count (median over the four seeds; "
             "> 1 = the fit lost quality), and the decision-vector size 3 × (free control points):\n")
    L.append("| n_p − n_p(ANCP) | HV gen 0 | HV final | seed objective ratio | decision variables |")
    L.append("|---:|---:|---:|---:|---:|")
    for d in sorted(a["fig8_evidence"]):
        e = a["fig8_evidence"][d]
        L.append(f"| {d:+d} | {_f(e['gen0'][0], 3)} | {_f(e['end'][0], 3)} | {_f(e['seed_ratio'][0], 3)} | "
                 f"{_f(e['n_var'][0], 0)} |")
    L.append("\nThe tension at eq. 13 (fewer points scoring higher) read four ways (issue 19, item 1): on the "
             "figure's shared per-scenario normalisation; on the same ideal/nadir without the best/worst "
             "scaling; each offset against n_p + 0 alone, normalised on those two fronts; and the populations "
             "compared at equal evaluation counts (HV of the feasible non-dominated members, shared "
             "ideal/nadir). Counts: scenarios where the offset scores above n_p + 0.\n")
    L.extend(fig8_readings_lines(a.get("fig8_readings", {})))
    L.append("\n![HV vs n_p](ancp_hv.png)\n")

    f9 = a["fig9"]
    L.append("## Fig. 9 — niching (H-NSGA-III with vs without)\n")
    L.append(f"Paper: {PAPER_FIG9}. Ours:\n")
    L.append("| measure | with niching | without |")
    L.append("|---|---:|---:|")
    L.append(f"| final normalised HV (mean ± σ) | {_f(f9['final_on'][0], 2)} ± {_f(f9['final_on'][1], 2)} | "
             f"{_f(f9['final_off'][0], 2)} ± {_f(f9['final_off'][1], 2)} |")
    L.append(f"| evaluations to the first population with a feasible path | {_f(f9['first_on'][0], 0)} | "
             f"{_f(f9['first_off'][0], 0)} |")
    L.append(f"| evaluations niching saves to reach the other run's final HV (mean curves; negative: "
             f"the run without niching is ahead) | {_f(f9['saved_mean_curve'], 0)} | — |")
    L.append(f"| the same per scenario, mean ± σ | {_f(f9['saved'][0], 0)} ± {_f(f9['saved'][1], 0)} | — |")
    L.append(f"| niches merged after, mean evaluations | {_f(f9['merged'][0], 0)} "
             f"({f9['merged'][2]} runs) | — |")
    forced = f9.get("forced", 0)
    L.append(f"| runs whose niches never all became feasible | {f9['still_niched'] + forced} / "
             f"{len(a['fig9_scenarios'])}"
             + (f" ({forced} merged anyway after {a['settings'].get('niche_stall_generations')} stalled "
                "generations)" if forced else "") + " | — |")
    L.append(f"| seeds feasible on the EA maps before any evolution (all scenarios) | "
             f"{sum(a['seeds_feasible'].values())} / {sum(a['n_seeds'].values())} | — |")
    if "test" in f9:
        L.append(f"\nMann–Whitney on the final normalised HV: p = {_p(f9['test']['p'])}.")
    L.append("\nThe HV traces of a scenario are normalised as in the paper: objectives by the ideal/nadir of "
             "the two final fronts, HV scaled to the worst and best HV over all generations of both runs.")
    L.append("\nPer scenario: " + "; ".join(
        f"{k} {_f(v['final_on'], 2)}/{_f(v['final_off'], 2)} (first feasible {_f(v['first_feasible_on'], 0)}/"
        f"{_f(v['first_feasible_off'], 0)}, merged {v['merged_at']})" for k, v in a["fig9_scenarios"].items()))
    L.append("\n![niching](niching_convergence.png)\n")

    L.append(f"## Table 3 — deviation from the best value found (H-NSGA-III front, {a['table3_n']} scenarios)\n")
    L.append("Rows: the front's extreme point of each objective and its knee point (min-max normalised "
             "distance to the ideal, `missionplanner.selection.knee_point`); columns in the paper's order; "
             "value = (f − f_best) / f_best over the same front. Median over scenarios, paper in brackets "
             "(one example scenario there).\n")
    L.append("| solution | " + " | ".join(TABLE3_ORDER) + " |")
    L.append("|---|" + "---:|" * len(TABLE3_ORDER))
    idx = [OBJECTIVES.index(o) for o in TABLE3_ORDER]
    for row in (*TABLE3_ORDER, "knee"):
        if row not in a["table3"]:
            continue
        med = a["table3"][row]["median"]
        title = "knee point" if row == "knee" else f"best {row}"
        L.append(f"| {title} | " + " | ".join(f"{med[i]:.0f} % ({PAPER_TABLE3[row][c]} %)"
                                             for c, i in enumerate(idx)) + " |")
    if a.get("ceiling") is not None:
        L.append("\n" + ceiling_line(a["ceiling"]))
    if a["table3_example"]:
        name, dev, size = a["table3_example"]
        L.append(f"\nExample scenario {name} (front of {size}): knee point " + ", ".join(
            f"{TABLE3_ORDER[c]} {dev['knee'][i]:.0f} %" for c, i in enumerate(idx)) + ".")
    L.append("")

    L.append("## Wall time per run\n")
    L.append("| run | mean s | σ | runs | total s | of it Dijkstra seeds + ANCP, mean s |")
    L.append("|---|---:|---:|---:|---:|---:|")
    for k, (m, sd, n, tot, pre) in sorted(a["walls"].items()):
        L.append(f"| {k} | {m:.1f} | {sd:.1f} | {n} | {tot:.0f} | {pre:.1f} |")
    L.append(f"\nRuns finished: {meta['finished']} of {meta['expected']} "
             f"({meta['stored']} reused from the store; their wall times are from when they ran). "
             f"Wall time per run includes its own Dijkstra seeds and ANCP.")
    if a["errors"]:
        L.append("\nFailed runs:\n")
        L.extend(f"- {e}" for e in a["errors"])
    L.append("")
    L.append("## Where the results differ from the paper, and why\n")
    L.extend(discussion(a))
    L.append("")
    L.append("## Known differences from the paper's setup\n")
    L.append("- 10 scenarios by default instead of 100.")
    if meta["map"] == "sf_downtown":
        L.append("- The SF extract has no landuse/park/water polygons and no OpenCelliD cells (6 OSM communication "
                 "masts south of the box instead), so the noise and radio maps differ from the paper's Figs. 4–5.")
    elif meta["map"] == "paris":
        L.append(f"- Paris is not the paper's city but the authors' released test scenario (VIAS, "
                 f"`{_display(PARIS_DIR)}`): box {meta['box']}, computed from its `scenario_info.json` (NW origin, "
                 "500 × 500 m) by `box_from_nw_origin`. Their own square lies in a transverse Mercator on the 0° "
                 "meridian, turned about 1.7° against north, so its corners lie up to 15 m from this "
                 "north-aligned box's. Their grid is 5 × 5 × 10 m; the runs here keep Table 1's resolution.")
    else:
        L.append(f"- {meta['map']} is not the paper's city; its box is {meta['box']}.")
    L.append("- The paper does not say how it treats fronts without feasible members; here they score HV 0.")
    L.append("- Fig. 8 in the paper scans n_p = 5…30 absolutely; here ANCP's count ± 5 and ± 10.")
    L.append("- Table 3 in the paper is one scenario; here the median over scenarios (and one example).")
    L.append("- The authors' released code (NikHoh/VIAS 0.1, 2024, after the paper) is not the paper's setup: "
             "DEAP NSGA-III with one-point crossover and Gaussian mutation, 84 weighted Dijkstra seeds, τ = 0.3 "
             "m/m, and the straight line among the hybrid's initial paths with a forced merge of a stalled niche. "
             "The planner follows the paper; the last two are the settings `hybrid_straight_line` and "
             "`niche_stall_generations` (off by default), measured against the defaults in "
             "`benchmarks/results/SETTINGS_COMPARISON_*.md` (`benchmarks/compare_settings.py`).")
    text = "\n".join(L) + "\n"

    S: list[str] = []
    S.append(f"# Paper reproduction summary — {meta['map']}, {n_use} scenarios, {meta['evaluations']} evaluations\n")
    last = meta.get("last_full_run")
    S.append(f"{meta['date']}, commit `{meta['commit']}`, {state}; wall {meta['wall'] / 60:.1f} min with "
             f"{meta['workers']} workers" + (f" ({meta['stored']} runs reused from the store" + (
                 f"; last full run {last['wall'] / 60:.1f} min, {last['date']}" if last else "") + ")"
                 if meta["stored"] else "") + f". Full report: `{meta['report']}` (regenerate with "
             f"`{meta['command']}`).")
    S.append(f"\nPlanner code: commit `{meta['commit']}`, planner-source hash `{meta.get('code', '?')}` (the "
             "stored runs are keyed by it, so a report regenerated later reads exactly these runs). "
             + blas_line(meta.get("blas") or {})
             + (f" {meta['note']}" if meta.get("note") else "")
             + (f" Settings: {', '.join(f'`{k}={v!r}`' for k, v in meta['overrides'].items())}."
                if meta.get("overrides") else " Settings: the defaults.")
             + (f" Box W,S,E,N {meta['requested_bbox']} (`--bbox`), towers `{meta['towers']}`."
                if meta.get("requested_bbox") or meta.get("towers") else ""))
    if quick:
        S.append("\n**Too few scenarios for significance.**")
    S.append("\n| optimizer | norm. HV (ours) | paper | GD (ours) | IGD (ours) | infeasible | MWU p (HV), "
             "two-sided | one-sided (hybrid better) |")
    S.append("|---|---:|---:|---:|---:|---:|---:|---:|")
    for n in SOLVERS:
        t = a["table2"][n]
        p = a["tests"][n]["hv_norm"]["p"] if n in a["tests"] else None
        p1 = a["tests"][n].get("hv_norm_1s", {}).get("p", math.nan) if n in a["tests"] else None
        S.append(f"| {n} | {_pct(t['hv_norm'][0])} ± {_f(t['hv_norm'][1], 2)} | {PAPER_TABLE2[n][0]:.0%} | "
                 f"{_f(t['gd'][0])} | {_f(t['igd'][0])} | {t['infeasible']}/{n_use} | "
                 f"{'' if p is None else _p(p)} | {'' if p1 is None else _p(p1)} |")
    S.append("\n| check | result | evidence |")
    S.append("|---|---|---|")
    for what, ok, ev in checks(a):
        S.append(f"| {what} | {'n/a' if ok is None else ('PASS' if ok else 'FAIL')} | {ev} |")
    S.extend(summary_details(a))
    return text, "\n".join(S) + "\n"


def blas_counts(results: Sequence[dict[str, Any]]) -> dict[str, int]:
    """How many finished runs each BLAS build and kernel family computed (`runlog.writer.blas_kernels`)."""
    counts: dict[str, int] = {}
    for r in results:
        if not r.get("error"):
            key = r.get("blas") or "not recorded"
            counts[key] = counts.get(key, 0) + 1
    return counts


def blas_line(counts: dict[str, int]) -> str:
    """The report's sentence on the BLAS kernels of its runs; a mix is said, because one random seed gives
    one result per CPU family (README, "Reproducibility")."""
    if not counts:
        return ""
    named = ", ".join(f"`{k}` ({n} runs)" for k, n in sorted(counts.items(), key=lambda kv: -kv[1]))
    if len(counts) == 1:
        return f"BLAS kernels: {named}."
    return (f"BLAS kernels: **mixed**, {named}: these runs come from more than one CPU family, whose last bits "
            "differ, so this set as a whole is not reproduced bit for bit on any one machine (the statistics "
            "are unaffected).")


def summary_details(a: dict[str, Any]) -> list[str]:
    """SUMMARY.md's sections after the checks: strata, distributions, Fig. 8 readings, Fig. 9,
    Table 3 (issue 19's acceptance, every number from the stored runs)."""
    S: list[str] = []
    if a.get("strata"):
        S.append("\n### Table 2 by stratum\n")
        S.append("Normalised HV μ per solver; p: hybrid vs standard, Mann–Whitney two-sided / one-sided.\n")
        S.extend(strata_table(a["strata"]))
    dq, nq = a.get("distance_quartiles"), a.get("n_p_quartiles")
    if dq:
        S.append("\nStart–goal distance min / quartiles / max: " + " / ".join(f"{v:.0f}" for v in dq) + " m.")
    if nq:
        S.append("ANCP n_p min / quartiles / max: " + " / ".join(f"{v:g}" for v in nq)
                 + f"; Spearman ρ(n_p, distance) = {_f(a.get('np_distance_corr', math.nan), 2)}.")
    f8 = a["fig8"]
    S.append("\n### Fig. 8\n")
    S.append("Mean normalised HV by offset: " + ", ".join(
        f"{d:+d}: {_f(f8[d][0], 2)} (n = {f8[d][2]})" for d in sorted(f8)) + ".\n")
    S.extend(fig8_readings_lines(a.get("fig8_readings", {})))
    f9 = a["fig9"]
    S.append("\n### Fig. 9\n")
    S.append(f"Final normalised HV with / without niching {_f(f9['final_on'][0], 2)} / {_f(f9['final_off'][0], 2)} "
             f"(p = {_p(f9.get('test', {}).get('p', math.nan))}, two-sided, {len(a.get('fig9_scenarios', {}))} "
             f"scenarios); niches merged after {_f(f9['merged'][0], 0)} evaluations on average "
             f"({f9['merged'][2]} runs); H-NSGA-III runs still niched at the end: {f9['still_niched']}"
             + (f" (+{f9['forced']} force-merged)" if f9.get("forced") else "") + "; all hybrids still niched "
             "at the end: " + ", ".join(f"{n} {k}" for n, k in a.get("ended_niched", {}).items()) + ".")
    t3 = a.get("table3", {})
    if t3:
        idx = [OBJECTIVES.index(o) for o in TABLE3_ORDER]
        S.append(f"\n### Table 3 (H-NSGA-III fronts, median of {a['table3_n']} scenarios; paper in brackets)\n")
        S.append("| solution | " + " | ".join(TABLE3_ORDER) + " |")
        S.append("|---|" + "---:|" * len(TABLE3_ORDER))
        for row in (*TABLE3_ORDER, "knee"):
            if row in t3:
                med = t3[row]["median"]
                S.append(f"| {'knee point' if row == 'knee' else 'best ' + row} | " + " | ".join(
                    f"{med[i]:.0f} % ({PAPER_TABLE3[row][c]} %)" for c, i in enumerate(idx)) + " |")
        if a.get("ceiling") is not None:
            S.append("\n" + ceiling_line(a["ceiling"]))
    return S


def strata_table(strata: dict[str, Any]) -> list[str]:
    """Markdown rows of Table 2 by stratum (`table2_by_stratum`)."""
    L = ["| stratum | n | " + " | ".join(SOLVERS) + " | " + " | ".join(f"p {lb}" for _, lb in ALGORITHMS) + " |",
         "|---|---:|" + "---:|" * (len(SOLVERS) + len(ALGORITHMS))]
    for name, row in strata.items():
        L.append(f"| {name} | {row['n']} | " + " | ".join(_pct(row[n][0]) for n in SOLVERS) + " | "
                 + " | ".join(f"{_p(row[f'p {lb}'])} / {_p(row.get(f'p1 {lb}', math.nan))}"
                              for _, lb in ALGORITHMS) + " |")
    return L


def fig8_readings_lines(r: dict[str, Any]) -> list[str]:
    """Markdown of `fig8_readings`: the comparison of each offset with n_p + 0 under each reading."""
    if not r.get("offsets"):
        return ["No Fig. 8 runs to compare."]
    cps = r["checkpoints"]
    L = ["| n_p − n_p(ANCP) | scenarios | above n_p+0: shared norm. (the figure) | shared, unscaled HV | "
         "pair-normalised HV (median ratio HV_d/HV_0; Wilcoxon p) | "
         + " | ".join(f"population HV at {c} evaluations" for c in cps) + " | evaluations spent |",
         "|---:|---:|---:|---:|---:|" + "---:|" * len(cps) + "---:|"]
    for d in r["offsets"]:
        row = r["per_offset"][d]
        n = row["n"]
        L.append(f"| {d:+d} | {n} | {row['shared_wins']}/{n} | {row['raw_wins']}/{n} (ratio "
                 f"{_f(row['raw_ratio'], 3)}) | {row['pair_wins']}/{n} ({_f(row['pair_ratio'], 3)}; "
                 f"p = {_p(row['pair_p'])}) | " + " | ".join(f"{row['at'][c]}/{n}" for c in cps)
                 + f" | {_f(row['evaluations'][0], 0)} |")
    L.append(f"\nn_p + 0 spent {_f(r['evaluations_0'][0], 0)} evaluations on average.")
    if r.get("by_stratum"):
        offs = [0, *r["offsets"]]
        L.append("\nFig. 8 by stratum (mean normalised HV per offset, shared normalisation; n_p quartiles):\n")
        L.append("| stratum | scenarios | n_p min / median / max | " + " | ".join(f"{d:+d}" for d in offs) + " |")
        L.append("|---|---:|---|" + "---:|" * len(offs))
        for name, row in r["by_stratum"].items():
            q = row["n_p"]
            L.append(f"| {name} | {row['n']} | " + (f"{q[0]:g} / {q[2]:g} / {q[4]:g}" if q else "n/a") + " | "
                     + " | ".join(_f(row[d][0], 2) for d in offs) + " |")
    return L


def ceiling_line(c: dict[str, Any]) -> str:
    """One sentence: Pareto paths above the legal ceiling (issue 19, item 3)."""
    if not c.get("runs"):
        return "Pareto paths above the legal ceiling: not recorded in these runs (stored before the heights were kept)."
    q, hq = c["noise_optimum_top"], c["highest"]
    return (f"Pareto paths above the {c['limit']:g} m legal ceiling (H-NSGA-III): {c['above']} of {c['paths']} "
            f"({_pct(c['above'] / c['paths']) if c['paths'] else 'n/a'}), in {c['runs_above']} of {c['runs']} runs; "
            f"highest point of the noise-optimal path min / median / max {q[0]:.0f} / {q[2]:.0f} / {q[4]:.0f} m; "
            f"highest point of each front {hq[0]:.0f} / {hq[2]:.0f} / {hq[4]:.0f} m.")


def _jsonable(o: Any) -> Any:
    if isinstance(o, dict):
        return {str(k): _jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_jsonable(v) for v in o]
    if isinstance(o, np.ndarray):
        return _jsonable(o.tolist())
    if isinstance(o, (np.floating, float)):
        return None if math.isnan(float(o)) else float(o)
    if isinstance(o, np.integer):
        return int(o)
    return o


def _display(path: Path) -> str:
    """A path relative to the repository when it lies inside it (as the summary shows it)."""
    try:
        return str(path.resolve().relative_to(REPO))
    except ValueError:
        return str(path)
