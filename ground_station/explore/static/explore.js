// The Pareto explorer's page (issue 17): plain JavaScript, no build step. The 3-D view (view3d.js, WebGL)
// and the parallel coordinates (parcoords.js, a 2-D canvas) are the page's own; plotly.js, loaded after
// the page is ready, draws the selected path's altitude profile.
//
// Everything that reacts to the user's hand (brushing, colouring, the weight sliders) runs here in the
// page, on data fetched once; the server is asked only for what it alone knows (a path's mission, the
// export files, the upload). The ids and data-* markers below are the contract the browser tests and
// benchmarks/bench_explore.py rely on (see the README's "Pareto explorer").
"use strict";

(() => {
  // ---------------------------------------------------------------- server
  // The session token rides in the page's URL, as Jupyter's does; every request carries it, and the
  // server refuses state-changing requests without it.
  const TOKEN = new URLSearchParams(location.search).get("token") || "";

  async function api(path, options = {}) {
    const headers = { "X-Explore-Token": TOKEN, ...(options.headers || {}) };
    return answer(await fetch(path, { ...options, headers }));
  }

  async function answer(response) {
    const isJson = (response.headers.get("content-type") || "").includes("json");
    const body = isJson ? await response.json() : null;
    if (!response.ok) {
      const why = (body && (body.error || body.detail)) || response.statusText;
      throw new Error(`${why} (HTTP ${response.status})`);
    }
    return body;
  }

  const withToken = (path) => `${path}?token=${encodeURIComponent(TOKEN)}`;

  // ---------------------------------------------------------------- state
  const state = {
    run: null,
    members: [],            // run.pareto, in index order
    byIndex: new Map(),     // K -> member
    paths: new Map(),       // K -> {x, y, z}
    overview: new Map(),    // K -> the path simplified for the view of all paths
    seeds: [],
    city: null,
    colorBy: 0,             // objective shown by colour
    ranges: [],             // per objective: list of [lo, hi] brushed ranges (empty: no filter)
    shown: new Set(),       // K of the members inside every brushed range
    selected: null,
    details: new Map(),     // K -> /api/path/K answer, so that slider moves do not refetch
    detailTicket: 0,        // a newer selection wins over an older fetch still in flight
    uploading: false,
  };

  const $ = (selector) => document.querySelector(selector);
  const el = (tag, props = {}, children = []) => {
    const node = Object.assign(document.createElement(tag), props);
    for (const child of [].concat(children)) node.append(child);
    return node;
  };

  // The overview of all paths drops the points that lie within this share of the scene's size of the
  // line through their neighbours (the selected path with a quarter of it): software WebGL's frame time
  // grows with the segments drawn, and 2.4 m on SF's 2 km is about a pixel of the whole view.
  const OVERVIEW_TOLERANCE = 0.0012;

  // The same stops in the 3-D view and the parallel coordinates, so a colour means one value in both.
  const VIRIDIS = ["#440154", "#414487", "#2a788e", "#22a884", "#7ad151", "#fde725"];
  const ACCENT = "#e4572e";
  const PLOT_CONFIG = { displaylogo: false, responsive: true };

  // ---------------------------------------------------------------- formatting
  const number = new Intl.NumberFormat("en", { maximumSignificantDigits: 4 });
  const fmt = (v) => (v === null || v === undefined || !Number.isFinite(v) ? "—" : number.format(v));
  const fixed = (v, digits) => (v === null || v === undefined || !Number.isFinite(v) ? "—" : v.toFixed(digits));
  const unitOf = (j) => state.run.units[j] || "";
  const labelOf = (j) => (unitOf(j) ? `${state.run.objectives[j]} [${unitOf(j)}]` : state.run.objectives[j]);

  function duration(seconds) {
    if (!Number.isFinite(seconds)) return "—";
    const m = Math.floor(seconds / 60);
    const s = Math.round(seconds - 60 * m);
    return m ? `${m} min ${String(s).padStart(2, "0")} s` : `${s} s`;
  }

  // Two animation frames: the first draws, the second starts after that frame has been painted, so
  // timings end when the user can see the change.
  const afterPaint = () => new Promise((done) => requestAnimationFrame(() => requestAnimationFrame(done)));

  // ---------------------------------------------------------------- messages
  function showMessage(id, text, kind = "info") {
    let box = document.getElementById(`msg-${id}`);
    if (!box) {
      box = el("div", { id: `msg-${id}`, className: `message ${kind}` });
      $("#messages").append(box);
    }
    box.textContent = text;
  }

  function explainLimits(run) {
    if (!run.missions) {
      showMessage("missions", `Missions cannot be built for other paths: ${run.missions_problem || "the maps are not available"}.`,
        "warning");
    }
    if (!run.vehicle) {
      showMessage("vehicle", "No vehicle connected: upload is off. Start the explorer with --connect URL to upload.");
    }
    if (!state.city || state.city.buildings.x.length === 0) {
      showMessage("city", "This run log holds no city (an older log): the 3-D view shows the paths only.");
    }
  }

  // ---------------------------------------------------------------- filtering
  const insideRanges = (member) => state.ranges.every(
    (ranges, j) => ranges.length === 0 || ranges.some(([lo, hi]) => member.F[j] >= lo && member.F[j] <= hi));

  // The parallel coordinates report their bands by objective (axes can be reordered by dragging).
  function readBrushes(ranges) {
    state.ranges = state.run.objectives.map((_, j) => (ranges[j] || []).map(([lo, hi]) => [lo, hi]));
  }

  // A brush changes which ranges of the 3-D view's path buffer are drawn, nothing else: no buffer is
  // rebuilt and the buildings are not touched.
  async function applyFilter() {
    state.shown = new Set(state.members.filter(insideRanges).map((m) => m.index));
    state.view.setVisible(state.shown);
    for (const row of document.querySelectorAll("#pareto-table tbody tr")) {
      row.hidden = !state.shown.has(Number(row.dataset.index));
    }
    showCount();
    await state.view.frame();
    performance.measure("brush", "brush-start");
    document.body.dataset.shown = String(state.shown.size);
  }

  function showCount() {
    $("#shown-count").textContent = `${state.shown.size} of ${state.members.length} paths shown`;
  }

  // The brush is timed from the input event that ends it (the pointer release, its own timestamp);
  // a brush set from code (clear filters) from the call.
  function onBrush(ranges, event) {
    const at = event && Number.isFinite(event.timeStamp) && event.timeStamp > 0 ? event.timeStamp : performance.now();
    performance.mark("brush-start", { startTime: at });
    readBrushes(ranges);
    applyFilter().catch(reportError);
  }

  function clearBrushes() {
    if (!state.parcoords.clear()) onBrush(state.parcoords.ranges());
  }

  // ---------------------------------------------------------------- colours
  const STOPS = VIRIDIS.map((hex) => [1, 3, 5].map((p) => parseInt(hex.slice(p, p + 2), 16)));
  function viridis(t) {
    const f = Math.min(1, Math.max(0, Number.isFinite(t) ? t : 0)) * (STOPS.length - 1);
    const n = Math.min(STOPS.length - 2, Math.floor(f));
    const w = f - n;
    const c = STOPS[n].map((v, i) => Math.round(v + (STOPS[n + 1][i] - v) * w));
    return `rgb(${c[0]}, ${c[1]}, ${c[2]})`;
  }

  function colorRange(j) {
    const values = state.members.map((m) => m.F[j]).filter(Number.isFinite);
    return values.length ? [Math.min(...values), Math.max(...values)] : [0, 1];
  }

  // Each member's place on the colour scale of objective j, in [0, 1].
  function scaleValues(j) {
    const [lo, hi] = colorRange(j);
    const span = hi > lo ? hi - lo : 1;
    return new Map(state.members.map((m) => [m.index, (m.F[j] - lo) / span]));
  }

  function showColorbar(j) {
    const [lo, hi] = colorRange(j);
    const bar = $("#colorbar");
    bar.querySelector(".colorbar-title").textContent = labelOf(j);
    bar.querySelector(".colorbar-max").textContent = fmt(hi);
    bar.querySelector(".colorbar-min").textContent = fmt(lo);
    bar.querySelector(".colorbar-ramp").style.background = `linear-gradient(to top, ${VIRIDIS.join(", ")})`;
  }

  // ---------------------------------------------------------------- 3-D view
  function hoverText(member) {
    const lines = state.run.objectives.map((name, j) => `${name} ${fmt(member.F[j])} ${unitOf(j)}`);
    const flags = [member.knee ? "knee" : "", member.feasible ? "" : "infeasible"].filter(Boolean).join(", ");
    return `<b>path ${member.index}</b>${flags ? ` (${flags})` : ""}<br>${lines.join("<br>")}`;
  }

  // The path with the points that lie within `tolerance` (metres) of the chord through the points kept
  // around them left out (Douglas–Peucker, in 3-D); the ends are always kept.
  function simplified(path, tolerance) {
    const n = path.x.length;
    if (n <= 2) return path;
    const keep = new Uint8Array(n);
    keep[0] = 1; keep[n - 1] = 1;
    const stack = [[0, n - 1]];
    while (stack.length) {
      const [a, b] = stack.pop();
      const ax = path.x[a]; const ay = path.y[a]; const az = path.z[a];
      const dx = path.x[b] - ax; const dy = path.y[b] - ay; const dz = path.z[b] - az;
      const len2 = dx * dx + dy * dy + dz * dz;
      let worst = -1; let far = 0;
      for (let p = a + 1; p < b; p++) {
        const px = path.x[p] - ax; const py = path.y[p] - ay; const pz = path.z[p] - az;
        const t = len2 > 0 ? Math.min(1, Math.max(0, (px * dx + py * dy + pz * dz) / len2)) : 0;
        const d = Math.hypot(px - t * dx, py - t * dy, pz - t * dz);
        if (d > far) { far = d; worst = p; }
      }
      if (worst >= 0 && far > tolerance) {
        keep[worst] = 1;
        stack.push([a, worst], [worst, b]);
      }
    }
    const pick = (_, p) => keep[p] === 1;
    return { x: path.x.filter(pick), y: path.y.filter(pick), z: path.z.filter(pick) };
  }

  function sceneBox() {
    const c = state.city;
    const xs = [state.run.start[0], state.run.goal[0]];
    const ys = [state.run.start[1], state.run.goal[1]];
    let zmax = Math.max(state.run.start[2], state.run.goal[2], 1);
    for (const path of state.paths.values()) {
      xs.push(Math.min(...path.x), Math.max(...path.x));
      ys.push(Math.min(...path.y), Math.max(...path.y));
      zmax = Math.max(zmax, ...path.z);
    }
    if (c && c.buildings.x.length) {
      xs.push(c.extent[0], c.extent[2]); ys.push(c.extent[1], c.extent[3]); zmax = Math.max(zmax, c.extent[4]);
    }
    return { x: [Math.min(...xs), Math.max(...xs)], y: [Math.min(...ys), Math.max(...ys)], z: [0, 1.05 * zmax] };
  }

  async function drawView() {
    const container = $("#view3d");
    const view = new window.ExploreView3D(container, { stops: VIRIDIS });
    container.view = view;   // the browser tests and the benchmark ask it what it draws
    state.view = view;
    view.setScene({ box: sceneBox(), city: state.city });
    view.setPaths(state.members.filter((m) => state.overview.has(m.index))
      .map((m) => ({ id: m.index, ...state.overview.get(m.index) })));
    view.setValues(scaleValues(state.colorBy));
    if (state.seeds.length) view.setSeeds(state.seeds);
    view.setMarks([
      { point: state.run.start, text: "start", colour: "#2e7d32" },
      { point: state.run.goal, text: "goal", colour: "#c62828" },
    ]);
    view.on("hover", (k) => (state.byIndex.has(k) ? state.byIndex.get(k).hover : null));
    view.on("click", (k) => { if (state.byIndex.has(k)) select(k).catch(reportError); });
    showColorbar(state.colorBy);
    await view.frame();
  }

  function drawSelectedPath() {
    const path = state.paths.get(state.selected);
    if (!state.view || !path) return Promise.resolve();
    // a quarter of the overview's tolerance: finer, and without the jagged joins of 200 tiny segments
    state.view.setSelected(simplified(path, state.tolerance / 4), state.selected);
    return state.view.frame();
  }

  async function showSeeds(on) {
    state.view.setSeedsShown(on);
    await state.view.frame();
  }

  // ---------------------------------------------------------------- parallel coordinates
  // The members' colours on the objective shown; the knee is drawn last, thicker, in the accent colour.
  function parcoordsColours() {
    const values = scaleValues(state.colorBy);
    return state.members.map((m) => (m.knee ? ACCENT : viridis(values.get(m.index))));
  }

  async function drawParcoords() {
    const container = $("#parcoords");
    const dimensions = state.run.objectives.map((_, j) => ({
      label: labelOf(j), key: j, values: state.members.map((m) => m.F[j]),
    }));
    const emphasis = state.members.map((m, n) => (m.knee ? n : -1)).filter((n) => n >= 0);
    state.parcoords = new window.ExploreParcoords(container, { dimensions, colours: parcoordsColours(), emphasis, onBrush });
    container.pc = state.parcoords;
    await afterPaint();
  }

  async function recolour(j) {
    state.colorBy = j;
    state.view.setValues(scaleValues(j));
    showColorbar(j);
    state.parcoords.setColours(parcoordsColours());
    await state.view.frame();
  }

  // ---------------------------------------------------------------- weights
  // The same rule as missionplanner.selection.select(F, "weights:…"): among the feasible members (all
  // when none is), minimise the weighted sum of the objectives min–max normalised over that pool, a
  // constant objective counting 0; ties go to the first member, as np.argmin's do.
  function weightedChoice(members, weights) {
    let pool = members.filter((m) => m.feasible);
    if (pool.length === 0) pool = members.slice();
    pool.sort((a, b) => a.index - b.index);
    const n = weights.length;
    const lo = Array.from({ length: n }, (_, j) => Math.min(...pool.map((m) => m.F[j])));
    const hi = Array.from({ length: n }, (_, j) => Math.max(...pool.map((m) => m.F[j])));
    let best = pool[0].index;
    let bestScore = Infinity;
    for (const m of pool) {
      let score = 0;
      for (let j = 0; j < n; j++) score += ((m.F[j] - lo[j]) / (hi[j] > lo[j] ? hi[j] - lo[j] : 1)) * weights[j];
      if (score < bestScore) { bestScore = score; best = m.index; }
    }
    return best;
  }

  // The rule as --select takes it, so that the choice made here can be repeated on the command line.
  const ruleText = (weights) => "weights:" + weights
    .map((w, j) => (w ? `${state.run.objectives[j]}=${Number(w.toPrecision(3))}` : ""))
    .filter(Boolean).join(",");

  function buildWeights() {
    const box = $("#weights");
    const top = Math.max(...state.run.weights) || 1;
    state.run.objectives.forEach((name, j) => {
      const slider = el("input", {
        type: "range", min: "0", max: "1", step: "0.01", value: String(state.run.weights[j] / top),
      });
      slider.dataset.objective = name;
      slider.setAttribute("aria-label", `weight of ${name}`);
      const share = el("output", { className: "mono" });
      box.append(el("label", { className: "weight" }, [el("span", { textContent: name }), slider, share]));
      slider.addEventListener("input", onWeights);
    });
    showWeights(currentWeights());
  }

  const currentWeights = () => [...document.querySelectorAll("#weights input")].map((s) => Number(s.value));

  function showWeights(weights) {
    const total = weights.reduce((a, b) => a + b, 0);
    document.querySelectorAll("#weights output").forEach((out, j) => {
      out.textContent = total ? `${Math.round((100 * weights[j]) / total)} %` : "—";
    });
    $("#weights-rule").textContent = total
      ? `--select ${ruleText(weights)} → path ${weightedChoice(state.members, weights)}`
      : "all weights are zero: raise one to choose a path";
    return total > 0;
  }

  function onWeights() {
    const weights = currentWeights();
    if (!showWeights(weights)) return;
    const k = weightedChoice(state.members, weights);
    if (k !== state.selected) select(k).catch(reportError);
  }

  // ---------------------------------------------------------------- Pareto table
  function buildTable() {
    const table = $("#pareto-table");
    const headers = ["path", ...state.run.objectives.map((_, j) => labelOf(j)), ""];
    table.tHead.append(el("tr", {}, headers.map((text, col) => {
      const th = el("th", { textContent: text, scope: "col" });
      if (col <= state.run.objectives.length) {
        th.className = "sortable";
        th.title = "sort";
        th.addEventListener("click", () => sortTable(col));
      }
      return th;
    })));
    const body = table.tBodies[0];
    for (const member of state.members) {
      const flags = [member.knee ? "knee" : "", member.feasible ? "" : "infeasible"].filter(Boolean);
      const row = el("tr", { tabIndex: 0 }, [
        el("td", { textContent: String(member.index), className: "num" }),
        ...member.F.map((v) => el("td", { textContent: fmt(v), className: "num" })),
        el("td", {}, flags.map((f) => el("span", { className: `badge ${f}`, textContent: f }))),
      ]);
      row.dataset.index = String(member.index);
      row.addEventListener("click", () => select(member.index).catch(reportError));
      row.addEventListener("keydown", (event) => {
        if (event.key === "Enter" || event.key === " ") { event.preventDefault(); select(member.index).catch(reportError); }
      });
      body.append(row);
    }
  }

  function sortTable(col) {
    const body = $("#pareto-table").tBodies[0];
    const key = (row) => (col === 0 ? Number(row.dataset.index) : state.byIndex.get(Number(row.dataset.index)).F[col - 1]);
    const ascending = body.dataset.sortedBy !== String(col);
    const rows = [...body.rows].sort((a, b) => (ascending ? key(a) - key(b) : key(b) - key(a)));
    body.dataset.sortedBy = ascending ? String(col) : "";
    body.append(...rows);
  }

  function markSelectedRow() {
    for (const row of document.querySelectorAll("#pareto-table tbody tr")) {
      const on = Number(row.dataset.index) === state.selected;
      row.classList.toggle("selected", on);
      row.setAttribute("aria-selected", String(on));
      if (on) revealInTable(row);
    }
  }

  // Scrolls the table's own box only: scrollIntoView would also scroll the page away from what the
  // user is looking at (the sliders, the 3-D view).
  function revealInTable(row) {
    const box = row.closest(".table-scroll");
    const head = row.closest("table").tHead.offsetHeight;
    const top = row.offsetTop - head;
    const bottom = row.offsetTop + row.offsetHeight;
    if (top < box.scrollTop) box.scrollTop = top;
    else if (bottom > box.scrollTop + box.clientHeight) box.scrollTop = bottom - box.clientHeight;
  }

  // ---------------------------------------------------------------- selection and detail
  async function select(k) {
    state.selected = k;
    markSelectedRow();
    const ticket = ++state.detailTicket;
    const drawn = drawSelectedPath();
    $("#detail-title").textContent = `Path ${k}`;
    let detail = state.details.get(k);
    if (!detail) {
      $("#detail").classList.add("loading");
      try {
        detail = await api(`/api/path/${k}`);
      } finally {
        if (ticket === state.detailTicket) $("#detail").classList.remove("loading");
      }
      state.details.set(k, detail);
    }
    await drawn;
    if (ticket !== state.detailTicket) return;   // the user has moved on
    await renderDetail(detail);
    document.body.dataset.selected = String(k);
  }

  async function renderDetail(detail) {
    const member = state.byIndex.get(detail.index);
    $("#detail-badges").replaceChildren(...[
      member.knee ? "knee" : "", detail.feasible ? "feasible" : "infeasible",
    ].filter(Boolean).map((f) => el("span", { className: `badge ${f}`, textContent: f })));
    renderObjectives(detail);
    renderMission(detail);
    renderActions(detail);
    await renderProfile(detail);
  }

  // Table 3's form: the value, the best found over the feasible set, and how far above it this path is.
  function renderObjectives(detail) {
    $("#objective-table").tBodies[0].replaceChildren(...state.run.objectives.map((name, j) => {
      const dev = detail.deviation_pct[j];
      const devText = Number.isFinite(dev) ? `${dev >= 0 ? "+" : ""}${dev.toFixed(1)} %` : "—";
      return el("tr", {}, [
        el("th", { textContent: name, scope: "row" }),
        el("td", { textContent: `${fmt(detail.F[j])} ${unitOf(j)}`, className: "num" }),
        el("td", { textContent: `${fmt(state.run.best[j])} ${unitOf(j)}`, className: "num" }),
        el("td", { textContent: devText, className: `num ${dev === 0 ? "best" : ""}` }),
      ]);
    }));
  }

  // Items in MAV_FRAME_MISSION (2), such as speed changes, carry no position: blank, not 0°, 0°.
  function positionCells(item) {
    const located = item.frame !== 2;
    return [fixed(item.lat, 7), fixed(item.lon, 7), fixed(item.alt, 1)]
      .map((text) => el("td", { textContent: located ? text : "", className: "num" }));
  }

  function renderMission(detail) {
    const mission = detail.mission;
    const body = $("#mission-table").tBodies[0];
    const warnings = $("#mission-warnings");
    if (!mission) {
      $("#mission-summary").replaceChildren(el("span", {
        className: "problem", textContent: `No mission for this path: ${detail.mission_problem || state.run.missions_problem || "it cannot be built"}.`,
      }));
      body.replaceChildren();
      warnings.replaceChildren();
      return;
    }
    const energy = mission.energy_wh === null ? "energy unknown" : `energy ${fmt(mission.energy_wh)} Wh`;
    $("#mission-summary").textContent =
      `${mission.items.length} items · flight time ${duration(mission.flight_time_s)} · ${energy}`;
    warnings.replaceChildren(...mission.warnings.map((w) => el("li", { textContent: w })));
    body.replaceChildren(...mission.items.map((item) => el("tr", {}, [
      el("td", { textContent: String(item.seq), className: "num" }),
      el("td", { textContent: item.name || String(item.command), title: `MAV_CMD ${item.command}` }),
      el("td", { textContent: String(item.frame), className: "num" }),
      ...positionCells(item),
      ...item.params.map((p) => el("td", { textContent: p === null ? "" : fmt(p), className: "num" })),
    ])));
  }

  // Where the path climbs or sinks more steeply than the vehicle can at cruise speed, it must slow
  // down: those stretches are drawn over the profile, so the limits are visible where they bite.
  function steepStretches(profile, limits) {
    const climb = limits.climb_mps / limits.speed_mps;
    const descent = limits.descent_mps / limits.speed_mps;
    const up = { x: [], y: [] };
    const down = { x: [], y: [] };
    for (let p = 1; p < profile.s.length; p++) {
      const ds = profile.s[p] - profile.s[p - 1];
      const slope = ds > 0 ? (profile.z[p] - profile.z[p - 1]) / ds : 0;
      const target = slope > climb ? up : slope < -descent ? down : null;
      if (!target) continue;
      target.x.push(profile.s[p - 1], profile.s[p], null);
      target.y.push(profile.z[p - 1], profile.z[p], null);
    }
    return { up, down };
  }

  async function renderProfile(detail) {
    const { profile, limits } = detail;
    const traces = [];
    if (profile.ground && profile.ground.some((g) => g !== null)) {
      traces.push({ x: profile.s, y: profile.ground, name: "ground / roofs", mode: "lines", fill: "tozeroy",
        line: { color: "#9aa3ad", width: 1 }, fillcolor: "rgba(154,163,173,0.35)", hoverinfo: "skip" });
    }
    traces.push({ x: profile.s, y: profile.z, name: "path", mode: "lines", line: { color: "#2a788e", width: 2 },
      hovertemplate: "%{x:.0f} m along, %{y:.1f} m up<extra></extra>" });
    const { up, down } = steepStretches(profile, limits);
    traces.push({ ...up, name: "climb-limited (slower than cruise)", mode: "lines",
      line: { color: ACCENT, width: 4 }, hoverinfo: "skip" });
    traces.push({ ...down, name: "descent-limited (slower than cruise)", mode: "lines",
      line: { color: "#7b3294", width: 4 }, hoverinfo: "skip" });
    const deg = (rate) => ((Math.atan(rate / limits.speed_mps) * 180) / Math.PI).toFixed(0);
    $("#limits").textContent = `Limits: climb ≤ ${fmt(limits.climb_mps)} m/s, descent ≤ ${fmt(limits.descent_mps)} m/s, ` +
      `cruise ${fmt(limits.speed_mps)} m/s (at cruise speed at most ${deg(limits.climb_mps)}° up, ` +
      `${deg(limits.descent_mps)}° down).`;
    await loadPlotly();
    return window.Plotly.react($("#profile"), traces, {
      margin: { l: 50, r: 10, t: 30, b: 40 }, paper_bgcolor: "rgba(0,0,0,0)", plot_bgcolor: "#fbfcfd",
      xaxis: { title: { text: "distance along the path [m]" }, zeroline: false },
      yaxis: { title: { text: "height [m]" }, rangemode: "tozero" },
      legend: { orientation: "h", x: 0, y: 1.02, yanchor: "bottom", font: { size: 10 } },
    }, { ...PLOT_CONFIG, displayModeBar: false });   // its buttons would cover the legend
  }

  // ---------------------------------------------------------------- exports and upload
  function renderActions(detail) {
    const ready = Boolean(detail.mission);
    for (const link of document.querySelectorAll("#exports a[data-format]")) {
      const name = `${detail.index}.${link.dataset.format}`;
      // The server names the file (Content-Disposition); `download` only says "save, don't open".
      if (ready) link.href = withToken(`/api/export/${name}`); else link.removeAttribute("href");
      link.classList.toggle("disabled", !ready);
      link.setAttribute("aria-disabled", String(!ready));
    }
    const button = $("#upload");
    button.disabled = !ready || !state.run.vehicle || state.uploading;
    button.title = !state.run.vehicle ? "no vehicle connected (--connect URL)" : !ready ? "this path has no mission" : "";
  }

  const pause = (ms) => new Promise((done) => setTimeout(done, ms));

  // The upload answer comes when the upload has finished; meanwhile the progress is polled, so a
  // long transfer shows how far it has got.
  async function pollProgress(running) {
    const bar = $("#upload-progress");
    while (running.on) {
      try {
        const p = await api("/api/upload/progress");
        if (!running.on) break;
        bar.max = Math.max(p.total, 1);
        bar.value = p.done;
        if (p.message) $("#upload-status").textContent = p.message;
      } catch (err) {
        break;   // the final answer reports the outcome
      }
      await pause(200);
    }
  }

  async function upload() {
    const k = state.selected;
    const status = $("#upload-status");
    const bar = $("#upload-progress");
    state.uploading = true;
    $("#upload").disabled = true;
    bar.hidden = false;
    bar.value = 0;
    status.className = "";
    status.textContent = `Uploading path ${k}…`;
    document.body.dataset.upload = "running";
    const running = { on: true };
    const polling = pollProgress(running);
    let outcome = "failed";
    try {
      const result = await api("/api/upload", {
        method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify({ index: k }),
      });
      if (result.ok && result.verified) {
        outcome = "verified";
        status.textContent = `Path ${k}: ${result.items} items uploaded and verified. Log: ${result.log}`;
      } else if (result.ok) {
        outcome = "uploaded";
        status.textContent = `Path ${k}: ${result.items} items uploaded, not verified. Log: ${result.log}`;
      } else {
        status.textContent = `Upload failed: ${result.error}`;
      }
    } catch (err) {
      status.textContent = `Upload failed: ${err.message}`;
    } finally {
      running.on = false;
      await polling;
      bar.hidden = true;
      state.uploading = false;
      status.className = outcome === "failed" ? "problem" : "ok";
      const detail = state.details.get(state.selected);
      if (detail) renderActions(detail);
      document.body.dataset.upload = outcome;
    }
  }

  // ---------------------------------------------------------------- start
  function reportError(err) {
    console.error(err);
    showMessage("error", String(err.message || err), "error");
    document.body.dataset.error = String(err.message || err);
  }

  function fillHeader(run) {
    document.title = `Pareto explorer — ${run.name}`;
    $("#run-name").textContent = run.name;
    const vehicle = run.vehicle ? `vehicle connected (${run.firmware})` : `no vehicle (${run.firmware} missions)`;
    $("#run-facts").textContent = `${run.pareto.length} Pareto paths · ${vehicle}`;
    $("#color-by").replaceChildren(...run.objectives.map((name, j) => el("option", { value: String(j), textContent: name })));
  }

  function bindControls() {
    $("#color-by").addEventListener("change", (event) => recolour(Number(event.target.value)).catch(reportError));
    $("#show-seeds").disabled = state.seeds.length === 0;
    $("#show-seeds").addEventListener("change", (event) => {
      showSeeds(event.target.checked).catch(reportError);
    });
    $("#clear-brush").addEventListener("click", clearBrushes);
    $("#upload").addEventListener("click", () => upload().catch(reportError));
  }

  function load(run, paths, city) {
    state.run = run;
    state.members = run.pareto.slice().sort((a, b) => a.index - b.index);
    for (const m of state.members) {
      m.hover = hoverText(m);
      state.byIndex.set(m.index, m);
    }
    state.city = city;
    for (const p of paths.paths) state.paths.set(p.index, p);
    const box = sceneBox();
    state.tolerance = OVERVIEW_TOLERANCE * Math.max(box.x[1] - box.x[0], box.y[1] - box.y[0]);
    for (const p of paths.paths) state.overview.set(p.index, simplified(p, state.tolerance));
    state.seeds = paths.seeds || [];
    state.ranges = run.objectives.map(() => []);
    state.shown = new Set(state.members.map((m) => m.index));
  }

  // plotly.js (4.8 MB to parse) draws only the altitude profile, so it is loaded once the 3-D view and
  // the parallel coordinates are up: its parsing no longer delays them.
  let plotlyLoaded = null;
  function loadPlotly() {
    plotlyLoaded = plotlyLoaded || new Promise((done, fail) => {
      if (window.Plotly) { done(); return; }
      const script = el("script", { src: "/static/plotly.min.js", async: true });
      script.addEventListener("load", () => (window.Plotly ? done() : fail(new Error("plotly.js did not define Plotly"))));
      script.addEventListener("error", () => fail(new Error("plotly.js did not load (/static/plotly.min.js)")));
      document.head.append(script);
    });
    return plotlyLoaded;
  }

  // data.js has asked for the data while the page loaded; without it, ask now.
  const requested = Promise.all(window.exploreRequests
    ? window.exploreRequests.map((request) => request.then(answer))
    : [api("/api/run"), api("/api/paths"), api("/api/city")]);
  requested.catch(() => {});   // reported by main()

  async function main() {
    const [run, paths, city] = await requested;
    performance.mark("explore-data");
    load(run, paths, city);
    fillHeader(run);
    explainLimits(run);
    buildTable();
    buildWeights();
    bindControls();
    showCount();
    // Marks of the parts, so that benchmarks/bench_explore.py can say where the time goes.
    await drawView();
    performance.mark("explore-view");
    await drawParcoords();
    performance.mark("explore-parcoords");
    await afterPaint();
    document.body.dataset.shown = String(state.shown.size);
    document.body.dataset.ready = "1";
    performance.mark("explore-ready");
    loadPlotly().catch(() => {});   // the profile reports it
    if (state.byIndex.has(run.selected)) await select(run.selected);
  }

  main().catch(reportError);
})();
