// The explorer's 3-D view (issue 17): a small hand-written WebGL view of the city and the Pareto paths.
//
// Why not plotly's gl3d scene: timed in headless Chromium on software WebGL (SwiftShader), its SF
// scene (2,090 buildings, 339 paths) took 2.4 s to first paint and a brush 0.8–1.4 s, plotly
// converting and uploading its traces again. Here every buffer is built once, a brush rewrites one
// visibility buffer of the paths, and the city's image and depth are cached while the camera is still,
// so that a frame without a camera move draws the paths only.
//
// Plain WebGL 1 with OES_element_index_uint (every WebGL 1 browser has it; the cache also wants
// WEBGL_depth_texture and EXT_frag_depth, and does without), so that any browser and SwiftShader run it. Picking renders ids as
// colours into an offscreen framebuffer at the one pixel under the pointer (buildings drawn as id 0,
// so that they hide the paths behind them, as on screen).
"use strict";

(() => {
  // ---------------------------------------------------------------- matrices (column-major)
  function multiply(a, b) {
    const out = new Float32Array(16);
    for (let c = 0; c < 4; c++) {
      for (let r = 0; r < 4; r++) {
        let s = 0;
        for (let k = 0; k < 4; k++) s += a[k * 4 + r] * b[c * 4 + k];
        out[c * 4 + r] = s;
      }
    }
    return out;
  }

  function perspective(fovy, aspect, near, far) {
    const f = 1 / Math.tan(fovy / 2);
    const out = new Float32Array(16);
    out[0] = f / aspect; out[5] = f; out[10] = (far + near) / (near - far); out[11] = -1;
    out[14] = (2 * far * near) / (near - far);
    return out;
  }

  const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
  const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
  const unit = (a) => { const n = Math.hypot(a[0], a[1], a[2]) || 1; return [a[0] / n, a[1] / n, a[2] / n]; };
  const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];

  function lookAt(eye, target, up) {
    const f = unit(sub(target, eye));
    const s = unit(cross(f, up));
    const u = cross(s, f);
    return new Float32Array([s[0], u[0], -f[0], 0, s[1], u[1], -f[1], 0, s[2], u[2], -f[2], 0,
      -dot(s, eye), -dot(u, eye), dot(f, eye), 1]);
  }

  // ---------------------------------------------------------------- shaders
  const MESH_VS = `
    attribute vec3 aPos; attribute vec3 aNormal;
    uniform mat4 uMVP; uniform vec3 uLight;
    varying float vShade;
    void main() {
      gl_Position = uMVP * vec4(aPos, 1.0);
      vShade = 0.55 + 0.45 * abs(dot(normalize(aNormal), uLight));
    }`;
  const MESH_FS = `
    precision mediump float;
    uniform vec3 uColor; uniform float uPick;
    varying float vShade;
    void main() { gl_FragColor = uPick > 0.5 ? vec4(0.0, 0.0, 0.0, 1.0) : vec4(uColor * vShade, 1.0); }`;

  // Thick lines: each segment is a quad whose corners are pushed sideways in screen space, since
  // WebGL draws lines one pixel wide.
  const LINE_VS = `
    attribute vec3 aPos; attribute vec3 aOther; attribute float aSide; attribute float aId;
    attribute vec3 aColor; attribute float aAlong; attribute float aShown;
    uniform mat4 uMVP; uniform vec2 uViewport; uniform float uWidth; uniform float uPick; uniform float uBias;
    varying vec3 vColor; varying float vAlong;
    void main() {
      if (aShown < 0.5) { gl_Position = vec4(2.0, 2.0, 2.0, 1.0); return; }   // outside the clip volume
      vec4 a = uMVP * vec4(aPos, 1.0);
      vec4 b = uMVP * vec4(aOther, 1.0);
      vec2 sa = a.xy / a.w * uViewport;
      vec2 sb = b.xy / b.w * uViewport;
      vec2 d = sb - sa;
      d = length(d) > 1e-6 ? normalize(d) : vec2(1.0, 0.0);
      a.xy += vec2(-d.y, d.x) * aSide * uWidth / uViewport * a.w;
      a.z -= uBias * a.w;   // drawn over what lies at the same depth (the selected path over itself)
      gl_Position = a;
      vAlong = aAlong;
      float id = aId + 1.0;
      vColor = uPick > 0.5 ? vec3(mod(id, 256.0) / 255.0, floor(id / 256.0) / 255.0, 0.0) : aColor;
    }`;
  const LINE_FS = `
    precision mediump float;
    uniform float uDash;
    varying vec3 vColor; varying float vAlong;
    void main() {
      if (uDash > 0.0 && mod(vAlong, 2.0 * uDash) > uDash) discard;
      gl_FragColor = vec4(vColor, 1.0);
    }`;
  const FLAT_VS = `
    attribute vec3 aPos; uniform mat4 uMVP;
    void main() { gl_Position = uMVP * vec4(aPos, 1.0); }`;
  const FLAT_FS = `
    precision mediump float; uniform vec3 uColor;
    void main() { gl_FragColor = vec4(uColor, 1.0); }`;

  // The cached city: its colour, and its depth written back so that the paths are hidden as before.
  const BLIT_VS = `
    attribute vec2 aCorner; varying vec2 vUv;
    void main() { vUv = aCorner * 0.5 + 0.5; gl_Position = vec4(aCorner, 0.0, 1.0); }`;
  const BLIT_FS = `
    #extension GL_EXT_frag_depth : enable
    precision highp float;
    uniform sampler2D uColour; uniform sampler2D uDepth; varying vec2 vUv;
    void main() { gl_FragColor = texture2D(uColour, vUv); gl_FragDepthEXT = texture2D(uDepth, vUv).r; }`;

  function compile(gl, vs, fs) {
    const program = gl.createProgram();
    for (const [type, source] of [[gl.VERTEX_SHADER, vs], [gl.FRAGMENT_SHADER, fs]]) {
      const shader = gl.createShader(type);
      gl.shaderSource(shader, source);
      gl.compileShader(shader);
      if (!gl.getShaderParameter(shader, gl.COMPILE_STATUS)) throw new Error(`WebGL shader: ${gl.getShaderInfoLog(shader)}`);
      gl.attachShader(program, shader);
    }
    gl.linkProgram(program);
    if (!gl.getProgramParameter(program, gl.LINK_STATUS)) throw new Error(`WebGL program: ${gl.getProgramInfoLog(program)}`);
    const info = { program, attrib: {}, uniform: {} };
    for (let n = 0; n < gl.getProgramParameter(program, gl.ACTIVE_ATTRIBUTES); n++) {
      const a = gl.getActiveAttrib(program, n);
      info.attrib[a.name] = gl.getAttribLocation(program, a.name);
    }
    for (let n = 0; n < gl.getProgramParameter(program, gl.ACTIVE_UNIFORMS); n++) {
      const u = gl.getActiveUniform(program, n);
      const name = u.name.replace(/\[0\]$/, "");
      info.uniform[name] = gl.getUniformLocation(program, u.name);
    }
    return info;
  }

  const rgb = (hex) => [1, 3, 5].map((p) => parseInt(hex.slice(p, p + 2), 16) / 255);

  // t in [0, 1] on the colour scale `stops` ([[r, g, b], …], 0–1), linearly between stops.
  function ramp(stops, t) {
    const f = Math.min(1, Math.max(0, Number.isFinite(t) ? t : 0)) * (stops.length - 1);
    const n = Math.min(stops.length - 2, Math.floor(f));
    const w = f - n;
    return stops[n].map((v, i) => v + (stops[n + 1][i] - v) * w);
  }

  // ---------------------------------------------------------------- geometry
  // A polyline list as segment quads: per vertex aPos, aOther, aSide, aId (8 floats), two triangles
  // per quad sharing its four corners (indexed: software WebGL shades each vertex it is given), and
  // the vertex range of each polyline (its colour and visibility).
  const LINE_STRIDE = 8;
  function lineGeometry(lines) {
    let segments = 0;
    for (const l of lines) segments += Math.max(0, l.x.length - 1);
    const data = new Float32Array(segments * 4 * LINE_STRIDE);
    const along = new Float32Array(segments * 4);
    const indices = new Uint32Array(segments * 6);
    const ranges = [];
    let v = 0;
    let e = 0;
    const put = (p, q, side, id, s) => {
      data.set([p[0], p[1], p[2], q[0], q[1], q[2], side, id], v * LINE_STRIDE);
      along[v] = s;
      v++;
    };
    for (const l of lines) {
      const first = v;
      let s = 0;
      for (let n = 0; n + 1 < l.x.length; n++) {
        const p = [l.x[n], l.y[n], l.z[n]];
        const q = [l.x[n + 1], l.y[n + 1], l.z[n + 1]];
        const t = s + Math.hypot(q[0] - p[0], q[1] - p[1], q[2] - p[2]);
        // corners: p on + and -, then q on + and - (q's "other" is p, so its sides are mirrored)
        const base = v;
        put(p, q, 1, l.id, s); put(p, q, -1, l.id, s); put(q, p, -1, l.id, t); put(q, p, 1, l.id, t);
        indices.set([base, base + 1, base + 2, base + 1, base + 3, base + 2], e);
        e += 6;
        s = t;
      }
      ranges.push({ id: l.id, first, count: v - first });
    }
    return { data, along, indices, ranges, vertices: v, elements: e };
  }

  // Flat-shaded triangles (one normal per face, from the exaggerated heights the view draws).
  function meshGeometry(mesh, zscale) {
    const triangles = mesh.i.length;
    const out = new Float32Array(triangles * 18);
    const { x, y, z } = mesh;
    for (let t = 0; t < triangles; t++) {
      const a = mesh.i[t]; const b = mesh.j[t]; const c = mesh.k[t];
      const pa = [x[a], y[a], z[a]]; const pb = [x[b], y[b], z[b]]; const pc = [x[c], y[c], z[c]];
      const n = unit(cross(sub([pb[0], pb[1], pb[2] * zscale], [pa[0], pa[1], pa[2] * zscale]),
        sub([pc[0], pc[1], pc[2] * zscale], [pa[0], pa[1], pa[2] * zscale])));
      out.set([...pa, ...n, ...pb, ...n, ...pc, ...n], t * 18);
    }
    return out;
  }

  // Null-separated x/y polylines (the city's streets, water, parks) as GL_LINES at height z.
  function groundLines(lines, z) {
    const out = [];
    for (let n = 0; n + 1 < lines.x.length; n++) {
      if (lines.x[n] === null || lines.x[n + 1] === null) continue;
      out.push(lines.x[n], lines.y[n], z, lines.x[n + 1], lines.y[n + 1], z);
    }
    return new Float32Array(out);
  }

  // Software WebGL (SwiftShader, llvmpipe) shades every sample: multisampling costs it 2–3 times the
  // frame (measured on SF), where a GPU does it for free. Probed once, on a throwaway context.
  let software = null;
  function softwareWebGL() {
    if (software === null) {
      const gl = document.createElement("canvas").getContext("webgl");
      const info = gl && gl.getExtension("WEBGL_debug_renderer_info");
      const name = info ? String(gl.getParameter(info.UNMASKED_RENDERER_WEBGL)) : "";
      software = /swiftshader|llvmpipe|software/i.test(name);
      const lose = gl && gl.getExtension("WEBGL_lose_context");
      if (lose) lose.loseContext();
    }
    return software;
  }

  // ---------------------------------------------------------------- the view
  const DEFAULT_EYE = [-0.75, -1.2, 0.75];   // the direction plotly's scene had, so the view looks the same

  class View3D {
    constructor(container, { stops, background = "#fbfcfd", antialias = !softwareWebGL() }) {
      this.container = container;
      this.canvas = document.createElement("canvas");
      this.canvas.className = "view3d-canvas";
      this.overlay = document.createElement("div");
      this.overlay.className = "view3d-overlay";
      this.tooltip = document.createElement("div");
      this.tooltip.className = "hover-label";
      this.tooltip.hidden = true;
      container.append(this.canvas, this.overlay, this.tooltip);
      const gl = this.canvas.getContext("webgl", { antialias, alpha: false, preserveDrawingBuffer: false });
      if (!gl) throw new Error("this browser has no WebGL: the 3-D view cannot be drawn");
      // 32-bit indices (the paths have more than 65,536 corners); every WebGL 1 browser has them
      if (!gl.getExtension("OES_element_index_uint")) throw new Error("this browser's WebGL lacks OES_element_index_uint");
      this.gl = gl;
      this.background = rgb(background);
      this.stops = stops.map(rgb);
      this.programs = { mesh: compile(gl, MESH_VS, MESH_FS), line: compile(gl, LINE_VS, LINE_FS), flat: compile(gl, FLAT_VS, FLAT_FS) };
      this.buffers = {};
      this.paths = null;         // {ranges, vertices}
      this.visible = null;       // Set of path ids drawn (null: all)
      this.selected = null;      // {id, vertices}
      this.seeds = null;
      this.showSeeds = false;
      this.marks = [];
      this.waiters = [];
      this.pending = false;
      this.frames = 0;
      this.handlers = { hover: () => {}, click: () => {} };
      this.dpr = Math.min(window.devicePixelRatio || 1, 2);
      this.resize();
      new ResizeObserver(() => { this.resize(); this.render(); }).observe(container);
      this.bindPointer();
    }

    // -------------------------------------------------------------- scene
    setScene({ box, city }) {
      this.sceneVersion = (this.sceneVersion || 0) + 1;
      const dx = box.x[1] - box.x[0] || 1;
      const dy = box.y[1] - box.y[0] || 1;
      this.box = box;
      this.size = Math.max(dx, dy);
      // True scale flattens a city into a sheet: heights get at least a quarter of the width.
      this.zscale = Math.max(1, (0.25 * this.size) / Math.max(box.z[1], 1));
      this.centre = [(box.x[0] + box.x[1]) / 2, (box.y[0] + box.y[1]) / 2, (box.z[1] * this.zscale) / 4];
      this.resetCamera();
      const gl = this.gl;
      const upload = (name, data) => {
        const buffer = this.buffers[name] || gl.createBuffer();
        gl.bindBuffer(gl.ARRAY_BUFFER, buffer);
        gl.bufferData(gl.ARRAY_BUFFER, data, gl.STATIC_DRAW);
        this.buffers[name] = buffer;
        return data.length;
      };
      const [x0, x1] = box.x; const [y0, y1] = box.y;
      const g = -0.2;   // the ground just under the streets, so that they do not flicker through it
      this.counts = {};
      this.counts.ground = upload("ground", new Float32Array([x0, y0, g, 0, 0, 1, x1, y0, g, 0, 0, 1, x1, y1, g, 0, 0, 1,
        x0, y0, g, 0, 0, 1, x1, y1, g, 0, 0, 1, x0, y1, g, 0, 0, 1])) / 6;
      const grid = [];
      const step = 100;
      for (let gx = Math.ceil(x0 / step) * step; gx <= x1; gx += step) grid.push(gx, y0, 0, gx, y1, 0);
      for (let gy = Math.ceil(y0 / step) * step; gy <= y1; gy += step) grid.push(x0, gy, 0, x1, gy, 0);
      this.counts.grid = upload("grid", new Float32Array(grid)) / 3;
      this.ground = [];
      for (const [kind, colour] of Object.entries({ streets: "#a3aab3", water: "#5b9bd5", parks: "#70ad47" })) {
        if (city && city[kind] && city[kind].x.length) {
          this.ground.push({ kind, colour: rgb(colour), count: upload(`ground-${kind}`, groundLines(city[kind], 0.05)) / 3 });
        }
      }
      const b = city && city.buildings;
      this.counts.buildings = b && b.i.length ? upload("buildings", meshGeometry(b, this.zscale)) / 6 : 0;
      this.render();
    }

    // A line set's vertex and index buffers: {vertex, index, along, ranges, vertices, elements}.
    lineSet(lines, old) {
      const gl = this.gl;
      const g = lineGeometry(lines);
      const set = old || { vertex: gl.createBuffer(), index: gl.createBuffer(), along: gl.createBuffer() };
      gl.bindBuffer(gl.ARRAY_BUFFER, set.vertex);
      gl.bufferData(gl.ARRAY_BUFFER, g.data, gl.STATIC_DRAW);
      gl.bindBuffer(gl.ARRAY_BUFFER, set.along);
      gl.bufferData(gl.ARRAY_BUFFER, g.along, gl.STATIC_DRAW);
      gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, set.index);
      gl.bufferData(gl.ELEMENT_ARRAY_BUFFER, g.indices, gl.STATIC_DRAW);
      return Object.assign(set, { ranges: g.ranges, vertices: g.vertices, elements: g.elements });
    }

    // The paths: [{id, x, y, z}]; drawn all until setVisible says otherwise.
    setPaths(paths) {
      this.paths = this.lineSet(paths, this.paths);
      this.uploadShown();
      this.render();
    }

    // Each path's colour as a value in [0, 1] on the colour scale: values.get(id). The colours are
    // computed here, once per path, rather than per vertex or fragment on the GPU.
    setValues(values) {
      if (!this.paths) return;
      const out = new Float32Array(this.paths.vertices * 3);
      for (const r of this.paths.ranges) {
        const c = ramp(this.stops, values.get(r.id) ?? 0);
        for (let v = r.first; v < r.first + r.count; v++) out.set(c, 3 * v);
      }
      const gl = this.gl;
      this.buffers.values = this.buffers.values || gl.createBuffer();
      gl.bindBuffer(gl.ARRAY_BUFFER, this.buffers.values);
      gl.bufferData(gl.ARRAY_BUFFER, out, gl.DYNAMIC_DRAW);
      this.render();
    }

    // The ids of the paths to draw (a brush). Hidden paths stay in the buffer, their vertices flagged,
    // so that the paths remain one draw call whatever is shown (not a range per shown path).
    setVisible(ids) {
      this.visible = ids ? new Set(ids) : null;
      this.uploadShown();
      this.render();
    }

    uploadShown() {
      if (!this.paths) return;
      const out = new Float32Array(this.paths.vertices);
      for (const r of this.paths.ranges) if (!this.visible || this.visible.has(r.id)) out.fill(1, r.first, r.first + r.count);
      const gl = this.gl;
      this.buffers.shown = this.buffers.shown || gl.createBuffer();
      gl.bindBuffer(gl.ARRAY_BUFFER, this.buffers.shown);
      gl.bufferData(gl.ARRAY_BUFFER, out, gl.DYNAMIC_DRAW);
    }

    shownPaths() {
      if (!this.paths) return [];
      return this.paths.ranges.filter((r) => !this.visible || this.visible.has(r.id)).map((r) => r.id);
    }

    setSelected(path, id) {
      const gl = this.gl;
      if (!path) { this.selected = null; this.render(); return; }
      this.selectedSet = this.lineSet([{ ...path, id }], this.selectedSet);
      this.selected = { id };
      this.render();
    }

    setSeeds(seeds) {
      this.seeds = this.lineSet(seeds.map((s, n) => ({ ...s, id: -1 - n })), this.seeds);
    }

    setSeedsShown(on) { this.showSeeds = on; this.render(); }

    // Labels pinned to scene points (start, goal): [{point, text, colour}].
    setMarks(marks) {
      this.overlay.replaceChildren();
      this.marks = marks.map((m) => {
        const node = document.createElement("span");
        node.className = "view3d-mark";
        node.textContent = m.text;
        node.style.background = m.colour;
        this.overlay.append(node);
        return { ...m, node };
      });
      this.render();
    }

    on(event, handler) { this.handlers[event] = handler; }

    // -------------------------------------------------------------- camera
    resetCamera() {
      const [ex, ey, ez] = DEFAULT_EYE;
      this.camera = { azimuth: Math.atan2(ey, ex), elevation: Math.atan2(ez, Math.hypot(ex, ey)),
        distance: 1.25, target: this.centre.slice() };
    }

    // Scene units are metres scaled by 1/size (the box's larger side is 1); heights also by zscale.
    matrices() {
      const { azimuth, elevation, distance, target } = this.camera;
      const s = 1 / this.size;
      const t = [target[0] * s, target[1] * s, target[2] * s];
      const eye = [t[0] + distance * Math.cos(elevation) * Math.cos(azimuth),
        t[1] + distance * Math.cos(elevation) * Math.sin(azimuth), t[2] + distance * Math.sin(elevation)];
      const model = new Float32Array([s, 0, 0, 0, 0, s, 0, 0, 0, 0, s * this.zscale, 0, 0, 0, 0, 1]);
      const view = lookAt(eye, t, [0, 0, 1]);
      const proj = perspective(Math.PI / 4, this.width / Math.max(this.height, 1), 0.01, 50);
      return multiply(proj, multiply(view, model));
    }

    // A scene point (metres) in CSS pixels from the canvas' top left, or null behind the camera.
    project(point) {
      const m = this.matrices();
      const [x, y, z] = point;
      const w = m[3] * x + m[7] * y + m[11] * z + m[15];
      if (w <= 0) return null;
      const px = (m[0] * x + m[4] * y + m[8] * z + m[12]) / w;
      const py = (m[1] * x + m[5] * y + m[9] * z + m[13]) / w;
      return [((px + 1) / 2) * this.cssWidth, ((1 - py) / 2) * this.cssHeight];
    }

    bindPointer() {
      const c = this.canvas;
      let drag = null;
      c.addEventListener("contextmenu", (e) => e.preventDefault());
      c.addEventListener("pointerdown", (e) => {
        drag = { x: e.clientX, y: e.clientY, moved: 0, pan: e.button === 2 || e.shiftKey, id: e.pointerId };
        c.setPointerCapture(e.pointerId);
        this.tooltip.hidden = true;
      });
      c.addEventListener("pointermove", (e) => {
        if (!drag) { this.hoverAt(e); return; }
        const dx = e.clientX - drag.x; const dy = e.clientY - drag.y;
        drag.x = e.clientX; drag.y = e.clientY; drag.moved += Math.abs(dx) + Math.abs(dy);
        const cam = this.camera;
        if (drag.pan) {
          const k = (cam.distance * this.size) / this.cssHeight;
          const sa = Math.sin(cam.azimuth); const ca = Math.cos(cam.azimuth);
          // the view's right is (-sin az, cos az), its forward on the ground -(cos az, sin az)
          cam.target[0] += k * (dx * sa - dy * ca);
          cam.target[1] += k * (-dx * ca - dy * sa);
        } else {
          cam.azimuth -= dx * 0.008;
          cam.elevation = Math.min(1.55, Math.max(0.02, cam.elevation + dy * 0.008));
        }
        this.render();
      });
      const end = (e) => {
        if (!drag) return;
        const click = drag.moved < 4 && e.type === "pointerup" && e.button === 0;
        drag = null;
        if (click) {
          const id = this.pickEvent(e);
          if (id !== null) this.handlers.click(id);
        }
      };
      c.addEventListener("pointerup", end);
      c.addEventListener("pointercancel", end);
      c.addEventListener("pointerleave", () => { if (!drag) this.tooltip.hidden = true; });
      c.addEventListener("wheel", (e) => {
        e.preventDefault();
        this.camera.distance = Math.min(20, Math.max(0.05, this.camera.distance * Math.exp(e.deltaY * 0.001)));
        this.render();
      }, { passive: false });
      c.addEventListener("dblclick", () => { this.resetCamera(); this.render(); });
    }

    pickEvent(e) {
      const r = this.canvas.getBoundingClientRect();
      return this.pick(e.clientX - r.left, e.clientY - r.top);
    }

    // Hover picks once per frame at most, whatever the rate of pointer events.
    hoverAt(e) {
      this.hoverEvent = e;
      if (this.hoverQueued) return;
      this.hoverQueued = true;
      requestAnimationFrame(() => {
        this.hoverQueued = false;
        const ev = this.hoverEvent;
        const r = this.canvas.getBoundingClientRect();
        const x = ev.clientX - r.left; const y = ev.clientY - r.top;
        const id = this.pick(x, y);
        const html = id === null ? null : this.handlers.hover(id);
        if (!html) { this.tooltip.hidden = true; return; }
        this.tooltip.innerHTML = html;
        this.tooltip.hidden = false;
        const left = Math.min(x + 14, this.cssWidth - this.tooltip.offsetWidth - 4);
        this.tooltip.style.left = `${Math.max(0, left)}px`;
        this.tooltip.style.top = `${Math.max(0, y - this.tooltip.offsetHeight - 8)}px`;
      });
    }

    // -------------------------------------------------------------- drawing
    resize() {
      const r = this.container.getBoundingClientRect();
      this.cssWidth = Math.max(1, Math.round(r.width));
      this.cssHeight = Math.max(1, Math.round(r.height));
      this.width = Math.round(this.cssWidth * this.dpr);
      this.height = Math.round(this.cssHeight * this.dpr);
      this.canvas.width = this.width;
      this.canvas.height = this.height;
      this.canvas.style.width = `${this.cssWidth}px`;
      this.canvas.style.height = `${this.cssHeight}px`;
      if (this.pickTarget) {
        const gl = this.gl;
        gl.deleteFramebuffer(this.pickTarget.fb);
        gl.deleteTexture(this.pickTarget.colour);
        gl.deleteRenderbuffer(this.pickTarget.depth);
        this.pickTarget = null;
      }
    }

    // Draws at the next animation frame (once, however many changes came before it).
    render() {
      if (this.pending || !this.box) return;
      this.pending = true;
      requestAnimationFrame(() => {
        this.pending = false;
        this.draw(false);
        this.frames++;
        this.placeMarks();
        const waiters = this.waiters.splice(0);
        // resolved at the frame after: by then the drawn one has been painted
        if (waiters.length) requestAnimationFrame(() => waiters.forEach((w) => w()));
      });
    }

    // Resolves once the pending changes have been drawn and painted.
    frame() {
      return new Promise((done) => {
        this.waiters.push(done);
        this.render();
      });
    }

    placeMarks() {
      for (const m of this.marks) {
        const p = this.project(m.point);
        m.node.hidden = !p;
        if (p) m.node.style.transform = `translate(${p[0]}px, ${p[1]}px) translate(-50%, -100%) translateY(-6px)`;
      }
    }

    // Binds a line set for the line program: its corners, and per vertex colour, distance along (for
    // dashes) and visibility from their buffers, or constant when none is given.
    bindLine(set, { colour = null, colours = null, dashed = false, shown = null }) {
      const gl = this.gl;
      const p = this.programs.line;
      gl.bindBuffer(gl.ARRAY_BUFFER, set.vertex);
      const F = 4;
      for (const [name, size, offset] of [["aPos", 3, 0], ["aOther", 3, 3], ["aSide", 1, 6], ["aId", 1, 7]]) {
        gl.enableVertexAttribArray(p.attrib[name]);
        gl.vertexAttribPointer(p.attrib[name], size, gl.FLOAT, false, LINE_STRIDE * F, offset * F);
      }
      const optional = (name, size, buffer, constant) => {
        if (buffer) {
          gl.bindBuffer(gl.ARRAY_BUFFER, buffer);
          gl.enableVertexAttribArray(p.attrib[name]);
          gl.vertexAttribPointer(p.attrib[name], size, gl.FLOAT, false, 0, 0);
        } else {
          gl.disableVertexAttribArray(p.attrib[name]);
          gl[`vertexAttrib${size}fv`](p.attrib[name], constant);
        }
      };
      optional("aColor", 3, colours, colour || [0, 0, 0]);
      optional("aAlong", 1, dashed ? set.along : null, [0]);
      optional("aShown", 1, shown, [1]);
      gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, set.index);
    }

    // What the static part of a frame depends on: when it is unchanged, the cached image is reused.
    staticKey() {
      const c = this.camera;
      return [c.azimuth, c.elevation, c.distance, ...c.target, this.width, this.height, this.sceneVersion].join(",");
    }

    // A frame: the city (from the cache when the camera has not moved since it was made), then the
    // paths. A brush, a selection or a recolouring so redraws only the paths: in software WebGL the
    // buildings are half of a frame.
    draw(pick) {
      const gl = this.gl;
      const mvp = this.matrices();
      gl.viewport(0, 0, this.width, this.height);
      gl.enable(gl.DEPTH_TEST);
      gl.depthFunc(gl.LEQUAL);
      if (pick) gl.clearColor(0, 0, 0, 1);
      else gl.clearColor(...this.background, 1);
      gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
      const cached = !pick && this.cache && this.cache.key === this.staticKey();
      if (cached) this.blitCache();
      else this.drawStatic(pick, mvp);
      this.drawLines(pick, mvp);
      if (!pick && !cached) this.scheduleCache();
    }

    // lines' attribute arrays must not stay enabled for programs that do not feed them
    disableAll() { for (let n = 0; n < 7; n++) this.gl.disableVertexAttribArray(n); }

    // The city (ground, grid, streets, water, parks, buildings); not pickable: black in the pick pass.
    drawStatic(pick, mvp) {
      const gl = this.gl;
      const flat = this.programs.flat;
      const mesh = this.programs.mesh;
      const disableAll = () => this.disableAll();

      // ground, grid, streets, water, parks (not pickable: drawn black in the pick pass)
      gl.useProgram(mesh.program);
      gl.uniformMatrix4fv(mesh.uniform.uMVP, false, mvp);
      gl.uniform3fv(mesh.uniform.uLight, unit([0.25, -0.5, 1]));
      gl.uniform1f(mesh.uniform.uPick, pick ? 1 : 0);
      const drawMesh = (name, count, colour) => {
        if (!count) return;
        disableAll();
        gl.bindBuffer(gl.ARRAY_BUFFER, this.buffers[name]);
        gl.enableVertexAttribArray(mesh.attrib.aPos);
        gl.vertexAttribPointer(mesh.attrib.aPos, 3, gl.FLOAT, false, 24, 0);
        gl.enableVertexAttribArray(mesh.attrib.aNormal);
        gl.vertexAttribPointer(mesh.attrib.aNormal, 3, gl.FLOAT, false, 24, 12);
        gl.uniform3fv(mesh.uniform.uColor, colour);
        gl.drawArrays(gl.TRIANGLES, 0, count);
      };
      drawMesh("ground", this.counts.ground, rgb("#f7f9fb"));
      if (!pick) {
        gl.useProgram(flat.program);
        gl.uniformMatrix4fv(flat.uniform.uMVP, false, mvp);
        const drawFlat = (name, count, colour) => {
          if (!count) return;
          disableAll();
          gl.bindBuffer(gl.ARRAY_BUFFER, this.buffers[name]);
          gl.enableVertexAttribArray(flat.attrib.aPos);
          gl.vertexAttribPointer(flat.attrib.aPos, 3, gl.FLOAT, false, 0, 0);
          gl.uniform3fv(flat.uniform.uColor, colour);
          gl.drawArrays(gl.LINES, 0, count);
        };
        drawFlat("grid", this.counts.grid, rgb("#dde2e7"));
        for (const g of this.ground) drawFlat(`ground-${g.kind}`, g.count, g.colour);
        gl.useProgram(mesh.program);
      }
      // the server winds every face counter-clockwise seen from outside (ground_station/explore/scene.py):
      // the faces turned away are not rasterised, a third less work for software WebGL
      gl.enable(gl.CULL_FACE);
      drawMesh("buildings", this.counts.buildings, rgb("#c3c9d1"));
      gl.disable(gl.CULL_FACE);
      disableAll();
    }

    drawLines(pick, mvp) {
      const gl = this.gl;
      const line = this.programs.line;
      const disableAll = () => this.disableAll();

      gl.useProgram(line.program);
      gl.uniformMatrix4fv(line.uniform.uMVP, false, mvp);
      gl.uniform2f(line.uniform.uViewport, this.width / 2, this.height / 2);
      gl.uniform1f(line.uniform.uPick, pick ? 1 : 0);
      gl.uniform1f(line.uniform.uDash, 0);
      gl.uniform1f(line.uniform.uBias, 0);
      const widen = (w) => (pick ? Math.max(w, 12) : w) * this.dpr;
      const U32 = gl.UNSIGNED_INT;
      if (this.paths && this.paths.elements && this.buffers.values) {
        disableAll();
        this.bindLine(this.paths, { colours: this.buffers.values, shown: this.buffers.shown });
        gl.uniform1f(line.uniform.uWidth, widen(4));
        gl.drawElements(gl.TRIANGLES, this.paths.elements, U32, 0);
      }
      if (this.selected && this.selectedSet.elements) {
        disableAll();
        this.bindLine(this.selectedSet, { colour: rgb("#e4572e") });
        gl.uniform1f(line.uniform.uWidth, widen(9));
        gl.uniform1f(line.uniform.uBias, 2e-4);
        gl.drawElements(gl.TRIANGLES, this.selectedSet.elements, U32, 0);
        gl.uniform1f(line.uniform.uBias, 0);
      }
      if (this.seeds && this.seeds.elements && this.showSeeds && !pick) {
        disableAll();
        this.bindLine(this.seeds, { colour: rgb("#8a8f98"), dashed: true });
        gl.uniform1f(line.uniform.uDash, 8);
        gl.uniform1f(line.uniform.uWidth, widen(2));
        gl.drawElements(gl.TRIANGLES, this.seeds.elements, U32, 0);
      }
      disableAll();
    }

    // The city's image and depth, made once the camera has been still for a moment (an idle time
    // task), so that the next frames without a camera move copy it instead of drawing the buildings.
    // Needs WEBGL_depth_texture and EXT_frag_depth (the depth is copied too, so that buildings still
    // hide the paths behind them); without them every frame draws everything.
    scheduleCache() {
      clearTimeout(this.cacheTimer);
      if (this.cache === false) return;
      this.cacheTimer = setTimeout(() => this.buildCache(), 300);
    }

    buildCache() {
      const gl = this.gl;
      if (this.cache === undefined || this.cache === null) {
        const depthTexture = gl.getExtension("WEBGL_depth_texture");
        const fragDepth = gl.getExtension("EXT_frag_depth");
        if (!depthTexture || !fragDepth) { this.cache = false; return; }
        this.programs.blit = compile(gl, BLIT_VS, BLIT_FS);
        this.buffers.corners = gl.createBuffer();
        gl.bindBuffer(gl.ARRAY_BUFFER, this.buffers.corners);
        gl.bufferData(gl.ARRAY_BUFFER, new Float32Array([-1, -1, 1, -1, 1, 1, -1, -1, 1, 1, -1, 1]), gl.STATIC_DRAW);
        this.cache = { key: null, fb: gl.createFramebuffer(), colour: gl.createTexture(), depth: gl.createTexture(), size: "" };
      }
      if (this.cache === false || !this.box) return;
      const c = this.cache;
      const size = `${this.width}x${this.height}`;
      if (c.size !== size) {
        const texture = (tex, format, type) => {
          gl.bindTexture(gl.TEXTURE_2D, tex);
          gl.texImage2D(gl.TEXTURE_2D, 0, format, this.width, this.height, 0, format, type, null);
          for (const [k, v] of [[gl.TEXTURE_MIN_FILTER, gl.NEAREST], [gl.TEXTURE_MAG_FILTER, gl.NEAREST],
            [gl.TEXTURE_WRAP_S, gl.CLAMP_TO_EDGE], [gl.TEXTURE_WRAP_T, gl.CLAMP_TO_EDGE]]) gl.texParameteri(gl.TEXTURE_2D, k, v);
        };
        texture(c.colour, gl.RGBA, gl.UNSIGNED_BYTE);
        texture(c.depth, gl.DEPTH_COMPONENT, gl.UNSIGNED_INT);
        gl.bindFramebuffer(gl.FRAMEBUFFER, c.fb);
        gl.framebufferTexture2D(gl.FRAMEBUFFER, gl.COLOR_ATTACHMENT0, gl.TEXTURE_2D, c.colour, 0);
        gl.framebufferTexture2D(gl.FRAMEBUFFER, gl.DEPTH_ATTACHMENT, gl.TEXTURE_2D, c.depth, 0);
        const complete = gl.checkFramebufferStatus(gl.FRAMEBUFFER) === gl.FRAMEBUFFER_COMPLETE;
        gl.bindFramebuffer(gl.FRAMEBUFFER, null);
        if (!complete) { this.cache = false; return; }
        c.size = size;
      }
      gl.bindFramebuffer(gl.FRAMEBUFFER, c.fb);
      gl.viewport(0, 0, this.width, this.height);
      gl.enable(gl.DEPTH_TEST);
      gl.depthFunc(gl.LEQUAL);
      gl.clearColor(...this.background, 1);
      gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
      this.drawStatic(false, this.matrices());
      gl.bindFramebuffer(gl.FRAMEBUFFER, null);
      c.key = this.staticKey();
      this.cacheBuilds = (this.cacheBuilds || 0) + 1;
    }

    blitCache() {
      const gl = this.gl;
      const p = this.programs.blit;
      const c = this.cache;
      this.disableAll();
      gl.useProgram(p.program);
      gl.activeTexture(gl.TEXTURE0);
      gl.bindTexture(gl.TEXTURE_2D, c.colour);
      gl.uniform1i(p.uniform.uColour, 0);
      gl.activeTexture(gl.TEXTURE1);
      gl.bindTexture(gl.TEXTURE_2D, c.depth);
      gl.uniform1i(p.uniform.uDepth, 1);
      gl.activeTexture(gl.TEXTURE0);
      gl.bindBuffer(gl.ARRAY_BUFFER, this.buffers.corners);
      gl.enableVertexAttribArray(p.attrib.aCorner);
      gl.vertexAttribPointer(p.attrib.aCorner, 2, gl.FLOAT, false, 0, 0);
      gl.depthFunc(gl.ALWAYS);   // the depth test must be on for the depth to be written
      gl.drawArrays(gl.TRIANGLES, 0, 6);
      gl.depthFunc(gl.LEQUAL);
      this.disableAll();
    }

    // The id of the path drawn at (x, y), CSS pixels from the canvas' top left, or null. Only that
    // pixel is shaded (scissor), into a framebuffer of its own: the screen is not touched.
    pick(x, y) {
      if (!this.box || !this.paths) return null;
      const gl = this.gl;
      const px = Math.floor(x * this.dpr);
      const py = Math.floor((this.cssHeight - y) * this.dpr);
      if (px < 0 || py < 0 || px >= this.width || py >= this.height) return null;
      if (!this.pickTarget) {
        const fb = gl.createFramebuffer();
        // a texture, not a renderbuffer: WebGL 1 renderbuffers have 4 or 5 bits per channel
        const colour = gl.createTexture();
        gl.bindTexture(gl.TEXTURE_2D, colour);
        gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGBA, this.width, this.height, 0, gl.RGBA, gl.UNSIGNED_BYTE, null);
        gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, gl.NEAREST);
        gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MAG_FILTER, gl.NEAREST);
        gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_S, gl.CLAMP_TO_EDGE);
        gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_T, gl.CLAMP_TO_EDGE);
        const depth = gl.createRenderbuffer();
        gl.bindRenderbuffer(gl.RENDERBUFFER, depth);
        gl.renderbufferStorage(gl.RENDERBUFFER, gl.DEPTH_COMPONENT16, this.width, this.height);
        gl.bindFramebuffer(gl.FRAMEBUFFER, fb);
        gl.framebufferTexture2D(gl.FRAMEBUFFER, gl.COLOR_ATTACHMENT0, gl.TEXTURE_2D, colour, 0);
        gl.framebufferRenderbuffer(gl.FRAMEBUFFER, gl.DEPTH_ATTACHMENT, gl.RENDERBUFFER, depth);
        this.pickTarget = { fb, colour, depth };
      }
      gl.bindFramebuffer(gl.FRAMEBUFFER, this.pickTarget.fb);
      gl.enable(gl.SCISSOR_TEST);
      gl.scissor(px, py, 1, 1);
      this.draw(true);
      const pixel = new Uint8Array(4);
      gl.readPixels(px, py, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, pixel);
      gl.disable(gl.SCISSOR_TEST);
      gl.bindFramebuffer(gl.FRAMEBUFFER, null);
      const id = pixel[0] + 256 * pixel[1] - 1;
      return id >= 0 ? id : null;
    }
  }

  window.ExploreView3D = View3D;
})();
