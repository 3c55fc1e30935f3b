// The explorer's parallel coordinates (issue 17): the lines on a 2-D canvas, the axes and brushes in SVG.
//
// Why not plotly's parcoords: in software WebGL (SwiftShader) its first draw of 339 lines took 2.4–3.6 s
// and each brush repainted it, where a 2-D canvas draws them in milliseconds.
//
// Drag along an axis to keep the lines whose value lies in that band (a new drag replaces the axis'
// band, a click without dragging clears it); drag an axis' title sideways to reorder the axes.
"use strict";

(() => {
  const SVG = "http://www.w3.org/2000/svg";
  const svg = (tag, attrs = {}) => {
    const node = document.createElementNS(SVG, tag);
    for (const [k, v] of Object.entries(attrs)) node.setAttribute(k, String(v));
    return node;
  };

  // "~s" of d3-format: SI prefix, trailing zeros trimmed (1.5k, 20, 0.35, 2M).
  const PREFIXES = { "-3": "n", "-2": "µ", "-1": "m", 0: "", 1: "k", 2: "M", 3: "G" };
  function si(v) {
    if (v === 0 || !Number.isFinite(v)) return String(v);
    const group = Math.max(-3, Math.min(3, Math.floor(Math.log10(Math.abs(v)) / 3)));
    const scaled = v / 10 ** (3 * group);
    return `${Number(scaled.toPrecision(3))}${PREFIXES[group]}`;
  }

  // About `count` round tick values over [lo, hi].
  function ticks(lo, hi, count = 5) {
    if (!(hi > lo)) return [lo];
    const raw = (hi - lo) / count;
    const mag = 10 ** Math.floor(Math.log10(raw));
    const step = [1, 2, 5, 10].map((m) => m * mag).find((s) => s >= raw);
    const out = [];
    for (let v = Math.ceil(lo / step) * step; v <= hi + step * 1e-9; v += step) out.push(Number(v.toPrecision(12)));
    return out;
  }

  const MARGIN = { l: 50, r: 50, t: 50, b: 20 };
  const DIM = "rgba(160, 168, 178, 0.35)";

  class Parcoords {
    // dimensions: [{label, key, values}] (key: what ranges() reports it under); colours: one CSS
    // colour per line; emphasis: line indices drawn last and thicker (the knee).
    constructor(container, { dimensions, colours, emphasis = [], onBrush = () => {} }) {
      this.container = container;
      this.dims = dimensions.map((d) => {
        const finite = d.values.filter(Number.isFinite);
        let lo = finite.length ? Math.min(...finite) : 0;
        let hi = finite.length ? Math.max(...finite) : 1;
        if (!(hi > lo)) { lo -= 0.5; hi += 0.5; }
        return { ...d, lo, hi, band: null };
      });
      this.order = this.dims.map((_, n) => n);
      this.colours = colours;
      this.emphasis = new Set(emphasis);
      this.onBrush = onBrush;
      this.canvas = document.createElement("canvas");
      this.svg = svg("svg", { class: "pc-axes" });
      container.append(this.canvas, this.svg);
      this.dpr = Math.min(window.devicePixelRatio || 1, 2);
      new ResizeObserver(() => this.layout()).observe(container);
      this.layout();
    }

    // Per key: [[lo, hi]] when the axis is brushed, [] otherwise.
    ranges() {
      const out = {};
      for (const d of this.dims) out[d.key] = d.band ? [d.band.slice()] : [];
      return out;
    }

    setColours(colours) { this.colours = colours; this.drawLines(); }

    // Clears every band; onBrush is told once.
    clear(event) {
      if (!this.dims.some((d) => d.band)) return false;
      for (const d of this.dims) d.band = null;
      this.drawAxes();
      this.drawLines();
      this.onBrush(this.ranges(), event);
      return true;
    }

    inside(line) {
      return this.dims.every((d) => !d.band || (d.values[line] >= d.band[0] && d.values[line] <= d.band[1]));
    }

    layout() {
      const r = this.container.getBoundingClientRect();
      this.width = Math.max(1, Math.round(r.width));
      this.height = Math.max(1, Math.round(r.height));
      this.canvas.width = Math.round(this.width * this.dpr);
      this.canvas.height = Math.round(this.height * this.dpr);
      this.canvas.style.width = `${this.width}px`;
      this.canvas.style.height = `${this.height}px`;
      this.svg.setAttribute("width", this.width);
      this.svg.setAttribute("height", this.height);
      this.drawAxes();
      this.drawLines();
    }

    axisX(position) {
      const n = this.order.length;
      const span = this.width - MARGIN.l - MARGIN.r;
      return n > 1 ? MARGIN.l + (span * position) / (n - 1) : MARGIN.l + span / 2;
    }

    y(dim, v) {
      const h = this.height - MARGIN.t - MARGIN.b;
      return MARGIN.t + (1 - (v - dim.lo) / (dim.hi - dim.lo)) * h;
    }

    value(dim, y) {
      const h = this.height - MARGIN.t - MARGIN.b;
      const f = 1 - (y - MARGIN.t) / h;
      return dim.lo + Math.min(1, Math.max(0, f)) * (dim.hi - dim.lo);
    }

    drawLines() {
      const ctx = this.canvas.getContext("2d");
      ctx.setTransform(this.dpr, 0, 0, this.dpr, 0, 0);
      ctx.clearRect(0, 0, this.width, this.height);
      const count = this.dims[0] ? this.dims[0].values.length : 0;
      const xs = this.order.map((_, p) => this.axisX(p));
      const trace = (line) => {
        ctx.beginPath();
        this.order.forEach((d, p) => {
          const v = this.dims[d].values[line];
          const y = Number.isFinite(v) ? this.y(this.dims[d], v) : this.height - MARGIN.b;
          if (p === 0) ctx.moveTo(xs[p], y); else ctx.lineTo(xs[p], y);
        });
        ctx.stroke();
      };
      const shown = [];
      ctx.lineWidth = 1;
      ctx.strokeStyle = DIM;
      for (let line = 0; line < count; line++) {
        if (this.inside(line)) shown.push(line); else trace(line);
      }
      ctx.lineWidth = 1.3;
      ctx.globalAlpha = 0.85;
      for (const line of shown) {
        if (this.emphasis.has(line)) continue;
        ctx.strokeStyle = this.colours[line];
        trace(line);
      }
      ctx.globalAlpha = 1;
      ctx.lineWidth = 3;
      for (const line of shown) {
        if (!this.emphasis.has(line)) continue;
        ctx.strokeStyle = this.colours[line];
        trace(line);
      }
    }

    drawAxes() {
      this.svg.replaceChildren();
      const top = MARGIN.t;
      const bottom = this.height - MARGIN.b;
      this.order.forEach((d, p) => {
        const dim = this.dims[d];
        const x = this.axisX(p);
        const g = svg("g", { class: "pc-axis", transform: `translate(${x},0)` });
        g.append(svg("line", { x1: 0, x2: 0, y1: top, y2: bottom, class: "pc-axis-line" }));
        for (const v of ticks(dim.lo, dim.hi)) {
          const y = this.y(dim, v);
          if (y - top < 8 || bottom - y < 8) continue;   // the range labels at the ends say it
          g.append(svg("line", { x1: -4, x2: 0, y1: y, y2: y, class: "pc-tick" }));
          const t = svg("text", { x: -6, y: y + 3, class: "pc-tick-label", "text-anchor": "end" });
          t.textContent = si(v);
          g.append(t);
        }
        for (const [v, y, cls] of [[dim.hi, top - 6, "pc-range"], [dim.lo, bottom + 12, "pc-range"]]) {
          const t = svg("text", { x: 0, y, class: cls, "text-anchor": "middle" });
          t.textContent = si(v);
          g.append(t);
        }
        const title = svg("text", { x: 0, y: top - 24, class: "pc-title", "text-anchor": "middle" });
        title.textContent = dim.label;
        g.append(title);
        if (dim.band) {
          const y0 = this.y(dim, dim.band[1]);
          const y1 = this.y(dim, dim.band[0]);
          g.append(svg("rect", { x: -6, width: 12, y: y0, height: Math.max(1, y1 - y0), class: "pc-band" }));
        }
        const area = svg("rect", { x: -12, width: 24, y: top, height: bottom - top, class: "pc-brush-area" });
        g.append(area);
        this.svg.append(g);
        this.bindBrush(area, dim, g);
        this.bindReorder(title, d);
      });
    }

    bindBrush(area, dim, group) {
      area.addEventListener("pointerdown", (e) => {
        e.preventDefault();
        area.setPointerCapture(e.pointerId);
        const box = this.svg.getBoundingClientRect();
        const y0 = e.clientY - box.top;
        let y1 = y0;
        const band = svg("rect", { x: -6, width: 12, y: y0, height: 0, class: "pc-band dragging" });
        group.insertBefore(band, area);
        const move = (ev) => {
          y1 = ev.clientY - box.top;
          band.setAttribute("y", Math.min(y0, y1));
          band.setAttribute("height", Math.abs(y1 - y0));
        };
        const up = (ev) => {
          area.removeEventListener("pointermove", move);
          area.removeEventListener("pointerup", up);
          area.removeEventListener("pointercancel", up);
          y1 = ev.clientY - box.top;
          // a click (no drag) clears the axis' band, as a click outside plotly's does
          dim.band = Math.abs(y1 - y0) < 3 ? null
            : [this.value(dim, Math.max(y0, y1)), this.value(dim, Math.min(y0, y1))];
          this.drawAxes();
          this.drawLines();
          this.onBrush(this.ranges(), ev);
        };
        area.addEventListener("pointermove", move);
        area.addEventListener("pointerup", up);
        area.addEventListener("pointercancel", up);
      });
    }

    bindReorder(title, d) {
      title.addEventListener("pointerdown", (e) => {
        e.preventDefault();
        title.setPointerCapture(e.pointerId);
        const box = this.svg.getBoundingClientRect();
        const group = title.parentNode;
        const move = (ev) => group.setAttribute("transform", `translate(${ev.clientX - box.left},0)`);
        const up = (ev) => {
          title.removeEventListener("pointermove", move);
          title.removeEventListener("pointerup", up);
          const x = ev.clientX - box.left;
          // the dragged axis goes where it was dropped among the others
          const at = new Map(this.order.map((o, p) => [o, o === d ? x : this.axisX(p)]));
          this.order = this.order.slice().sort((u, v) => at.get(u) - at.get(v));
          this.drawAxes();
          this.drawLines();
        };
        title.addEventListener("pointermove", move);
        title.addEventListener("pointerup", up);
      });
    }
  }

  window.ExploreParcoords = Parcoords;
})();
