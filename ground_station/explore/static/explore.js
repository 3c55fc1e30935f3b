// The Pareto explorer's page (issue 17): plain JavaScript on plotly.js, no build step.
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
    const response = await fetch(path, { ...options, headers });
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
    overview: new Map(),    // K -> the path thinned for the view of all paths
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

  // Trace numbers of the 3-D figure, set when it is drawn (streets, water and parks get a trace each
  // only when the city has them). Every trace costs WebGL programs to compile (seconds in software
  // WebGL) and every change to one makes plotly convert all of them again, so there are few: the
  // paths are ONE null-separated trace (rebuilding its arrays also redraws faster than toggling the
  // visibility of hundreds of traces, see benchmarks/bench_explore.py), start and goal are SVG
  // annotations, and the seeds are added only when asked for.
  const TRACE = { buildings: 0, paths: -1, selected: -1, seeds: -1 };
  const GROUND_COLOURS = { streets: "#a3aab3", water: "#5b9bd5", parks: "#70ad47" };
  // Points per path in the overview of all paths (the selected path is drawn in full): the cost of a
  // brush grows with the points plotly converts, and 60 still follow the curves at this scale.
  const OVERVIEW_POINTS = 60;

  // The same stops in the 3-D view and the parallel coordinates, so a colour means one value in both.
  const VIRIDIS = ["#440154", "#414487", "#2a788e", "#22a884", "#7ad151", "#fde725"];
  const ACCENT = "#e4572e";
  // plotly renders WebGL at twice the screen's resolution by default: four times the pixels to shade,
  // which software WebGL (and a weak GPU) pays on every frame. The screen's own ratio is as sharp.
  const PLOT_CONFIG = { displaylogo: false, responsive: true, plotGlPixelRatio: Math.min(window.devicePixelRatio || 1, 2) };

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

  // Two animation frames: the first lets plotly's WebGL scene draw, the second starts after that
  // frame has been painted, so timings end when the user can see the change.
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

  // Parcoords keeps its brushes in the input dimensions, one [lo, hi] or a list of them, and may
  // reorder the dimensions (axes can be dragged), so they are matched by label, not position.
  function readBrushes(parcoords) {
    state.ranges = state.run.objectives.map(() => []);
    for (const dim of parcoords.data[0].dimensions) {
      const j = dim.objective;
      const range = dim.constraintrange;
      if (j === undefined || !range || range.length === 0) continue;
      state.ranges[j] = Array.isArray(range[0]) ? range.map((r) => [r[0], r[1]]) : [[range[0], range[1]]];
    }
  }

  async function applyFilter() {
    state.shown = new Set(state.members.filter(insideRanges).map((m) => m.index));
    const arrays = pathArrays(state.members.filter((m) => state.shown.has(m.index)));
    if (!updatePathsInPlace(arrays)) {
      await Plotly.restyle($("#view3d"), {
        x: [arrays.x], y: [arrays.y], z: [arrays.z], text: [arrays.text], customdata: [arrays.customdata],
        "line.color": [arrays.color],
      }, [TRACE.paths]);
    }
    for (const row of document.querySelectorAll("#pareto-table tbody tr")) {
      row.hidden = !state.shown.has(Number(row.dataset.index));
    }
    showCount();
    await afterPaint();
    performance.measure("brush", "brush-start");
    document.body.dataset.shown = String(state.shown.size);
  }

  // Plotly.restyle converts and uploads every trace of a 3-D scene again, on SF the buildings' 160 000
  // mesh vertices for each brush (seconds in software WebGL). So the paths alone are updated through
  // the scene's own object for their trace, when this plotly.js has one (versions 2 to 4 do; else
  // restyle), and the figure's data is kept in step so that any later redraw shows the same paths.
  function updatePathsInPlace(arrays) {
    const view = $("#view3d");
    const scene = view._fullLayout && view._fullLayout.scene && view._fullLayout.scene._scene;
    const full = view._fullData && view._fullData[TRACE.paths];
    const object = scene && full && scene.traces && scene.traces[full.uid];
    if (!object || typeof object.update !== "function" || !scene.glplot) return false;
    const { x, y, z, text, customdata, color } = arrays;
    Object.assign(view.data[TRACE.paths], { x, y, z, text, customdata });
    view.data[TRACE.paths].line.color = color;
    object.update({ ...full, x, y, z, text, customdata, _length: x.length, line: { ...full.line, color } });
    scene.glplot.redraw();
    return true;
  }

  function showCount() {
    $("#shown-count").textContent = `${state.shown.size} of ${state.members.length} paths shown`;
  }

  // The input event that ends a brush is the pointer release on the parallel coordinates; plotly
  // reports the new range (plotly_restyle) after its own redraw, so the mark is set at the release when
  // there was one, and at the report otherwise (a brush set from code, as Plotly.restyle does).
  function watchBrushes(parcoords) {
    let pressed = false;
    let releasedAt = -Infinity;
    parcoords.addEventListener("pointerdown", () => { pressed = true; }, true);
    window.addEventListener("pointerup", () => {
      if (!pressed) return;
      pressed = false;
      releasedAt = performance.now();
      performance.mark("brush-start");
    }, true);
    parcoords.on("plotly_restyle", (event) => {
      const changed = Object.keys((event && event[0]) || {});
      if (!changed.some((key) => key.includes("constraintrange"))) return;
      if (performance.now() - releasedAt > 1000) performance.mark("brush-start");
      releasedAt = -Infinity;
      readBrushes(parcoords);
      applyFilter().catch(reportError);
    });
  }

  async function clearBrushes() {
    const parcoords = $("#parcoords");
    const update = {};
    parcoords.data[0].dimensions.forEach((_, p) => { update[`dimensions[${p}].constraintrange`] = null; });
    await Plotly.restyle(parcoords, update, [0]);
  }

  // ---------------------------------------------------------------- 3-D view
  function hoverText(member) {
    const lines = state.run.objectives.map((name, j) => `${name} ${fmt(member.F[j])} ${unitOf(j)}`);
    const flags = [member.knee ? "knee" : "", member.feasible ? "" : "infeasible"].filter(Boolean).join(", ");
    return `<b>path ${member.index}</b>${flags ? ` (${flags})` : ""}<br>${lines.join("<br>")}`;
  }

  // Every n-th point of a path, n such that at most `limit` remain, the last point always kept.
  function thinned(path, limit) {
    const step = Math.max(1, Math.ceil((path.x.length - 1) / (limit - 1)));
    const keep = (_, p) => p % step === 0 || p === path.x.length - 1;
    return { x: path.x.filter(keep), y: path.y.filter(keep), z: path.z.filter(keep) };
  }

  // One null-separated polyline of the given members, with per-point colour, hover text and index.
  function pathArrays(members) {
    const out = { x: [], y: [], z: [], color: [], text: [], customdata: [] };
    for (const member of members) {
      const path = state.overview.get(member.index);
      if (!path) continue;
      const value = member.F[state.colorBy];
      const text = member.hover;
      for (let p = 0; p < path.x.length; p++) {
        out.x.push(path.x[p]); out.y.push(path.y[p]); out.z.push(path.z[p]);
        out.color.push(value); out.text.push(text); out.customdata.push(member.index);
      }
      out.x.push(null); out.y.push(null); out.z.push(null);
      out.color.push(value); out.text.push(null); out.customdata.push(null);
    }
    return out;
  }

  function colorRange(j) {
    const values = state.members.map((m) => m.F[j]).filter(Number.isFinite);
    return values.length ? [Math.min(...values), Math.max(...values)] : [0, 1];
  }

  const viridisScale = (top = 1) => VIRIDIS.map((c, i) => [top * i / (VIRIDIS.length - 1), c]);

  function pathLine() {
    const [cmin, cmax] = colorRange(state.colorBy);
    return {
      width: 4, color: [], colorscale: viridisScale(), cmin, cmax: cmax > cmin ? cmax : cmin + 1, showscale: true,
      colorbar: { title: { text: labelOf(state.colorBy), side: "right" }, thickness: 12, len: 0.6 },
    };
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

  function sceneLayout(box) {
    const dx = box.x[1] - box.x[0] || 1;
    const dy = box.y[1] - box.y[0] || 1;
    // True scale flattens a city into a sheet: heights get at least a quarter of the width.
    const dz = Math.max(box.z[1] / Math.max(dx, dy), 0.25);
    const axis = (title, range) => ({
      title: { text: title }, range, backgroundcolor: "#f4f6f8", showbackground: true, gridcolor: "#dde2e7",
      zeroline: false,
    });
    return {
      margin: { l: 0, r: 0, t: 0, b: 0 }, paper_bgcolor: "rgba(0,0,0,0)", showlegend: false, uirevision: "keep",
      hoverlabel: { align: "left" },
      scene: {
        xaxis: axis("east [m]", box.x), yaxis: axis("north [m]", box.y), zaxis: axis("up [m]", box.z),
        aspectmode: "manual", aspectratio: { x: dx / Math.max(dx, dy), y: dy / Math.max(dx, dy), z: dz },
        camera: { eye: { x: -0.75, y: -1.2, z: 0.75 } },
      },
    };
  }

  // Streets, water and park outlines at z = 0, a trace per kind the city has: one colour per trace,
  // because per-point colours cost plotly a colour parse per point on every brush.
  function groundTraces(city) {
    return Object.entries(GROUND_COLOURS).filter(([kind]) => city[kind].x.length).map(([kind, colour]) => ({
      type: "scatter3d", mode: "lines", name: kind, x: city[kind].x, y: city[kind].y,
      z: city[kind].x.map((v) => (v === null ? null : 0)), line: { color: colour, width: 2 }, hoverinfo: "skip",
    }));
  }

  const endMark = (point, text, colour) => ({
    x: point[0], y: point[1], z: point[2], text, showarrow: true, arrowhead: 0, arrowcolor: colour, ax: 0, ay: -30,
    bgcolor: colour, bordercolor: colour, font: { color: "#fff", size: 11 }, borderpad: 2,
  });

  function seedTrace() {
    const out = { x: [], y: [], z: [], text: [] };
    for (const seed of state.seeds) {
      for (let p = 0; p < seed.x.length; p++) {
        out.x.push(seed.x[p]); out.y.push(seed.y[p]); out.z.push(seed.z[p]); out.text.push(`seed ${seed.name}`);
      }
      out.x.push(null); out.y.push(null); out.z.push(null); out.text.push(null);
    }
    return {
      type: "scatter3d", mode: "lines", name: "seeds", ...out,
      line: { color: "#8a8f98", width: 2, dash: "dash" }, hovertemplate: "%{text}<extra></extra>",
    };
  }

  async function showSeeds(on) {
    const view = $("#view3d");
    if (view.data.length > TRACE.seeds) {
      await Plotly.restyle(view, { visible: [on] }, [TRACE.seeds]);
    } else if (on) {
      await Plotly.addTraces(view, seedTrace());
    }
  }

  function viewTraces() {
    const c = state.city;
    const b = c.buildings;
    const all = pathArrays(state.members);
    const line = pathLine();
    line.color = all.color;
    return [
      {
        type: "mesh3d", name: "buildings", x: b.x, y: b.y, z: b.z, i: b.i, j: b.j, k: b.k, color: "#c3c9d1",
        flatshading: true, lighting: { ambient: 0.55, diffuse: 0.7, specular: 0.05, roughness: 0.9 },
        lightposition: { x: 1000, y: -2000, z: 4000 }, hoverinfo: "skip",
      },
      ...groundTraces(c),
      {
        type: "scatter3d", mode: "lines", name: "paths", x: all.x, y: all.y, z: all.z, text: all.text,
        customdata: all.customdata, line, hovertemplate: "%{text}<extra></extra>",
      },
      { type: "scatter3d", mode: "lines", name: "selected", x: [], y: [], z: [], text: [], customdata: [],
        line: { color: ACCENT, width: 9 }, hovertemplate: "%{text}<extra></extra>" },
    ];
  }

  async function drawView() {
    const view = $("#view3d");
    const traces = viewTraces();
    TRACE.paths = traces.findIndex((t) => t.name === "paths");
    TRACE.selected = TRACE.paths + 1;
    TRACE.seeds = traces.length;
    const layout = sceneLayout(sceneBox());
    layout.scene.annotations = [endMark(state.run.start, "start", "#2e7d32"), endMark(state.run.goal, "goal", "#c62828")];
    await Plotly.newPlot(view, traces, layout, PLOT_CONFIG);
    view.on("plotly_click", (event) => {
      const point = event && event.points && event.points[0];
      const k = point && point.customdata;
      if (k !== null && k !== undefined && state.byIndex.has(k)) select(k).catch(reportError);
    });
  }

  function drawSelectedPath() {
    const member = state.byIndex.get(state.selected);
    const path = state.paths.get(state.selected);
    if (!member || !path) return Promise.resolve();
    return Plotly.restyle($("#view3d"), {
      x: [path.x], y: [path.y], z: [path.z], text: [path.x.map(() => member.hover)],
      customdata: [path.x.map(() => member.index)],
    }, [TRACE.selected]);
  }

  // ---------------------------------------------------------------- parallel coordinates
  // Parcoords has no per-line width, so the knee is marked by colour: the members' values fill the
  // lower 95 % of the scale and the knee alone sits at the top, in the accent colour.
  function parcoordsLine() {
    const [lo, hi] = colorRange(state.colorBy);
    const span = hi > lo ? hi - lo : 1;
    const color = state.members.map((m) => (m.knee ? 1 : 0.95 * (m.F[state.colorBy] - lo) / span));
    return { color, cmin: 0, cmax: 1, colorscale: [...viridisScale(0.95), [0.96, ACCENT], [1, ACCENT]] };
  }

  async function drawParcoords() {
    const parcoords = $("#parcoords");
    const dimensions = state.run.objectives.map((_, j) => ({
      label: labelOf(j), objective: j, values: state.members.map((m) => m.F[j]), tickformat: "~s",
    }));
    await Plotly.newPlot(parcoords, [{
      type: "parcoords", dimensions, line: parcoordsLine(), labelangle: 0,
      labelfont: { size: 12 }, tickfont: { size: 10 }, rangefont: { size: 9 },
    }], { margin: { l: 50, r: 50, t: 50, b: 20 }, paper_bgcolor: "rgba(0,0,0,0)" },
    { ...PLOT_CONFIG, displayModeBar: false });   // its buttons would cover the last axis' label
    watchBrushes(parcoords);
  }

  async function recolour(j) {
    state.colorBy = j;
    const line = pathLine();
    const shown = pathArrays(state.members.filter((m) => state.shown.has(m.index)));
    await Promise.all([
      Plotly.restyle($("#view3d"), {
        "line.color": [shown.color], "line.cmin": [line.cmin], "line.cmax": [line.cmax],
        "line.colorbar.title.text": [labelOf(j)],
      }, [TRACE.paths]),
      Plotly.restyle($("#parcoords"), { "line.color": [parcoordsLine().color] }, [0]),
    ]);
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

  function renderProfile(detail) {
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
    return Plotly.react($("#profile"), traces, {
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
    $("#clear-brush").addEventListener("click", () => clearBrushes().catch(reportError));
    $("#upload").addEventListener("click", () => upload().catch(reportError));
  }

  function load(run, paths, city) {
    state.run = run;
    state.members = run.pareto.slice().sort((a, b) => a.index - b.index);
    for (const m of state.members) {
      m.hover = hoverText(m);
      state.byIndex.set(m.index, m);
    }
    for (const p of paths.paths) {
      state.paths.set(p.index, p);
      state.overview.set(p.index, thinned(p, OVERVIEW_POINTS));
    }
    state.seeds = paths.seeds || [];
    state.city = city;
    state.ranges = run.objectives.map(() => []);
    state.shown = new Set(state.members.map((m) => m.index));
  }

  // This script runs before plotly.js (index.html orders them), so the data is on its way while the
  // browser parses plotly's 4.8 MB; Plotly is used only once DOMContentLoaded says every deferred
  // script has run.
  const plotlyLoaded = new Promise((done, fail) => {
    if (window.Plotly) { done(); return; }
    document.addEventListener("DOMContentLoaded", () => (window.Plotly ? done()
      : fail(new Error("plotly.js did not load (/static/plotly.min.js)"))));
  });
  const requested = Promise.all([api("/api/run"), api("/api/paths"), api("/api/city")]);
  plotlyLoaded.catch(() => {});   // reported by main(), which awaits both
  requested.catch(() => {});

  async function main() {
    const [run, paths, city] = await requested;
    await plotlyLoaded;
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
    if (state.byIndex.has(run.selected)) await select(run.selected);
  }

  main().catch(reportError);
})();
