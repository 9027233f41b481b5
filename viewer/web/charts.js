/* Tail-sitter viewer overlay: a small canvas line chart (two layers: curves, then cursor).
 *
 * The curves, axes, phase bands and limit lines are drawn once into the base canvas (again only
 * when the data, the size or the zoom change); the moving parts (time cursor, operating points)
 * are drawn into a transparent canvas on top, so following playback costs one line per chart.
 * NaN samples break a curve (a gap) and never blank a chart.
 */
(function (T) {
  "use strict";

  const M = { left: 46, right: 8, top: 6, bottom: 18 };

  function niceStep(span, n) {
    const raw = span / Math.max(1, n);
    const p = Math.pow(10, Math.floor(Math.log10(raw)));
    const f = raw / p;
    return (f < 1.5 ? 1 : f < 3 ? 2 : f < 7 ? 5 : 10) * p;
  }
  function ticks(lo, hi, n) {
    if (!(hi > lo)) return [];
    const st = niceStep(hi - lo, n);
    const out = [];
    for (let v = Math.ceil(lo / st) * st; v <= hi + 1e-9 * st; v += st) out.push(Math.abs(v) < 1e-12 * st ? 0 : v);
    return out;
  }
  function tickLabel(v, st) {
    const d = st >= 1 ? 0 : Math.min(6, Math.ceil(-Math.log10(st) - 1e-9));
    return v.toFixed(d);
  }

  class Chart {
    /* opts: {xLabel, onPick(x, final), onZoom(x0, x1), height} */
    constructor(parent, opts) {
      this.opts = opts || {};
      this.box = T.el("div", { "class": "tsv-chart-plot" }, parent);
      this.base = T.el("canvas", { "class": "tsv-chart-base" }, this.box);
      this.top = T.el("canvas", { "class": "tsv-chart-top" }, this.box);
      this.series = [];
      this.bands = [];
      this.hlines = [];
      this.markers = [];
      this.dots = [];
      this.cursor = null;
      this.xr = null;  // [x0, x1] fixed x range (zoom), null = data
      this.yr = [0, 1];
      this.w = 0; this.h = 0;
      const self = this;
      let dragging = false;
      const pick = function (e, final) {
        const r = self.top.getBoundingClientRect();
        const px = e.clientX - r.left;
        if (self.opts.onPick) self.opts.onPick(self.xval(px), final);
      };
      this.top.addEventListener("pointerdown", function (e) {
        if (e.button !== 0) return;
        dragging = true;
        self.top.setPointerCapture(e.pointerId);
        pick(e, false);
        e.preventDefault();
      });
      this.top.addEventListener("pointermove", function (e) { if (dragging) pick(e, false); });
      this.top.addEventListener("pointerup", function (e) { if (dragging) { dragging = false; pick(e, true); } });
      this.top.addEventListener("pointercancel", function () { dragging = false; });
      this.top.addEventListener("wheel", function (e) {
        if (!self.opts.onZoom) return;
        e.preventDefault();
        const [x0, x1] = self.xRange();
        const r = self.top.getBoundingClientRect();
        const xm = self.xval(e.clientX - r.left);
        const f = e.deltaY > 0 ? 1.25 : 0.8;
        self.opts.onZoom(xm - (xm - x0) * f, xm + (x1 - xm) * f);
      }, { passive: false });
      this.top.addEventListener("dblclick", function () { if (self.opts.onZoom) self.opts.onZoom(null, null); });
    }

    /* series: [{x: Float64Array, y: Float32Array, k, color, width, dash, name}] */
    setSeries(s) { this.series = s; this.dirty = true; }
    setBands(b) { this.bands = b; this.dirty = true; }
    setHLines(h) { this.hlines = h; this.dirty = true; }
    setMarkers(m) { this.markers = m; this.dirty = true; }
    setXRange(r) { this.xr = r; this.dirty = true; }

    dataXRange() {
      let lo = Infinity, hi = -Infinity;
      for (const s of this.series) if (s.x.length) { lo = Math.min(lo, s.x[0]); hi = Math.max(hi, s.x[s.x.length - 1]); }
      if (this.opts.xSorted === false) {
        lo = Infinity; hi = -Infinity;
        for (const s of this.series) for (let i = 0; i < s.x.length; i++) { const v = s.x[i]; if (v < lo) lo = v; if (v > hi) hi = v; }
      }
      if (!(hi > lo)) { lo = isFinite(lo) ? lo - 1 : 0; hi = lo + 2; }
      return [lo, hi];
    }
    xRange() { return this.xr || this.opts.xFixed || this.dataXRange(); }

    yRangeOf(x0, x1) {
      let lo = Infinity, hi = -Infinity;
      for (const s of this.series) {
        if (s.noRange) continue;
        const k = s.k === undefined ? 1 : s.k;
        for (let i = 0; i < s.y.length; i++) {
          const xv = s.x[i];
          if (this.opts.xSorted !== false && (xv < x0 || xv > x1)) continue;
          const v = s.y[i] * k;
          if (v < lo) lo = v;
          if (v > hi) hi = v;
        }
      }
      for (const h of this.hlines) if (h.inRange) { lo = Math.min(lo, h.y); hi = Math.max(hi, h.y); }
      if (!isFinite(lo)) return [-1, 1];
      if (hi - lo < 1e-9 * Math.max(1, Math.abs(hi))) { const d = Math.max(1e-3, Math.abs(hi) * 0.05); lo -= d; hi += d; }
      const pad = 0.06 * (hi - lo);
      return [lo - pad, hi + pad];
    }

    resize() {
      const r = this.box.getBoundingClientRect();
      const w = Math.max(10, Math.floor(r.width)), h = Math.max(10, Math.floor(r.height));
      if (w === this.w && h === this.h) return false;
      this.w = w; this.h = h;
      const dpr = window.devicePixelRatio || 1;
      for (const c of [this.base, this.top]) {
        c.width = Math.round(w * dpr); c.height = Math.round(h * dpr);
        c.style.width = w + "px"; c.style.height = h + "px";
      }
      this.dirty = true;
      return true;
    }

    xpix(x) { const [x0, x1] = this.xRange(); return M.left + (x - x0) / (x1 - x0) * (this.w - M.left - M.right); }
    xval(px) { const [x0, x1] = this.xRange(); return x0 + (px - M.left) / (this.w - M.left - M.right) * (x1 - x0); }
    ypix(y) { const [y0, y1] = this.yr; return this.h - M.bottom - (y - y0) / (y1 - y0) * (this.h - M.top - M.bottom); }

    draw() {
      this.resize();
      if (!this.dirty) return;
      this.dirty = false;
      const ctx = this.base.getContext("2d");
      const dpr = window.devicePixelRatio || 1;
      ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
      ctx.clearRect(0, 0, this.w, this.h);
      const [x0, x1] = this.xRange();
      this.yr = this.opts.yFixed || this.yRangeOf(x0, x1);
      const L = M.left, R = this.w - M.right, Tp = M.top, B = this.h - M.bottom;
      ctx.font = "10px sans-serif";
      // phase bands
      for (const b of this.bands) {
        const a = Math.max(L, this.xpix(b.x0)), e = Math.min(R, this.xpix(b.x1));
        if (e <= a) continue;
        ctx.fillStyle = b.color;
        ctx.fillRect(a, Tp, e - a, B - Tp);
      }
      // grid and axes
      ctx.strokeStyle = "#e4e6ea"; ctx.lineWidth = 1; ctx.fillStyle = "#555";
      const yt = ticks(this.yr[0], this.yr[1], Math.max(2, Math.floor((B - Tp) / 28)));
      const yst = yt.length > 1 ? yt[1] - yt[0] : 1;
      ctx.textAlign = "right"; ctx.textBaseline = "middle";
      for (const v of yt) {
        const y = Math.round(this.ypix(v)) + 0.5;
        ctx.beginPath(); ctx.moveTo(L, y); ctx.lineTo(R, y); ctx.stroke();
        ctx.fillText(tickLabel(v, yst), L - 4, y);
      }
      const xt = ticks(x0, x1, Math.max(2, Math.floor((R - L) / 70)));
      const xst = xt.length > 1 ? xt[1] - xt[0] : 1;
      ctx.textAlign = "center"; ctx.textBaseline = "top";
      for (const v of xt) {
        const x = Math.round(this.xpix(v)) + 0.5;
        ctx.beginPath(); ctx.moveTo(x, Tp); ctx.lineTo(x, B); ctx.stroke();
        ctx.fillText(tickLabel(v, xst), x, B + 3);
      }
      ctx.strokeStyle = "#9aa0a6";
      ctx.strokeRect(L + 0.5, Tp + 0.5, R - L - 1, B - Tp - 1);
      ctx.save();
      ctx.beginPath(); ctx.rect(L, Tp, R - L, B - Tp); ctx.clip();
      for (const h of this.hlines) {
        const y = this.ypix(h.y);
        ctx.strokeStyle = h.color; ctx.lineWidth = h.width || 1.2; ctx.setLineDash(h.dash || [6, 4]);
        ctx.beginPath(); ctx.moveTo(L, y); ctx.lineTo(R, y); ctx.stroke();
        if (h.label) { ctx.fillStyle = h.color; ctx.textAlign = "left"; ctx.textBaseline = "bottom"; ctx.fillText(h.label, L + 4, y - 1); }
      }
      ctx.setLineDash([]);
      for (const s of this.series) this.drawSeries(ctx, s, x0, x1);
      for (const mk of this.markers) {
        const x = this.xpix(mk.x), y = this.ypix(mk.y);
        ctx.strokeStyle = mk.color; ctx.lineWidth = 1.4;
        const r = mk.r || 3;
        ctx.beginPath(); ctx.moveTo(x - r, y - r); ctx.lineTo(x + r, y + r); ctx.moveTo(x - r, y + r); ctx.lineTo(x + r, y - r); ctx.stroke();
      }
      ctx.restore();
    }

    drawSeries(ctx, s, x0, x1) {
      const xs = s.x, ys = s.y, k = s.k === undefined ? 1 : s.k, n = Math.min(xs.length, ys.length);
      if (!n) return;
      ctx.strokeStyle = s.color; ctx.lineWidth = s.width || 1.5; ctx.setLineDash(s.dash || []);
      ctx.lineJoin = "round";
      ctx.beginPath();
      const sorted = this.opts.xSorted !== false;
      const span = this.w - M.left - M.right;
      let i0 = 0, i1 = n - 1;
      if (sorted) {  // visible slice only, one sample either side
        while (i0 < n - 1 && xs[i0 + 1] < x0) i0++;
        while (i1 > 0 && xs[i1 - 1] > x1) i1--;
      }
      let pen = false;
      if (sorted && i1 - i0 > 4 * span) {
        // min/max per pixel column keeps every peak of a dense signal
        let col = -1, mn = 0, mx = 0, first = 0, last = 0;
        const flush = function (self) {
          if (col < 0) return;
          const x = M.left + col + 0.5;
          const a = self.ypix(first), b = self.ypix(mn), c = self.ypix(mx), d = self.ypix(last);
          if (!pen) { ctx.moveTo(x, a); pen = true; } else ctx.lineTo(x, a);
          ctx.lineTo(x, b); ctx.lineTo(x, c); ctx.lineTo(x, d);
        };
        for (let i = i0; i <= i1; i++) {
          const v = ys[i] * k;
          if (!isFinite(v)) { flush(this); col = -1; pen = false; continue; }
          const c = Math.floor((xs[i] - x0) / (x1 - x0) * span);
          if (c !== col) { flush(this); col = c; mn = mx = first = v; }
          if (v < mn) mn = v;
          if (v > mx) mx = v;
          last = v;
        }
        flush(this);
      } else {
        for (let i = i0; i <= i1; i++) {
          const v = ys[i] * k;
          if (!isFinite(v) || !isFinite(xs[i])) { pen = false; continue; }
          const x = this.xpix(xs[i]), y = this.ypix(v);
          if (!pen) { ctx.moveTo(x, y); pen = true; } else ctx.lineTo(x, y);
        }
      }
      ctx.stroke();
      ctx.setLineDash([]);
    }

    /* The moving layer: cursor at x (null: none) and dots [{x, y, color, r, ring}].  DOM elements
       moved by CSS transforms, not canvas pixels: following playback is compositing only, nothing
       is re-rasterised (that is what a software renderer pays for). */
    drawTop(x, dots) {
      if (!this.cursorEl) {
        this.cursorEl = T.el("div", { "class": "tsv-cursor" }, this.box);
        this.dotEls = [];
      }
      const L = M.left, R = this.w - M.right, Tp = M.top, B = this.h - M.bottom;
      const c = this.cursorEl;
      let px = NaN;
      if (x !== null && x !== undefined && isFinite(x)) px = Math.round(this.xpix(x));
      const show = isFinite(px) && px >= L && px <= R;
      const ct = "translate(" + px + "px," + Tp + "px)";
      if (show) {
        if (c.style.display) c.style.display = "";
        if (c.style.transform !== ct) c.style.transform = ct;
        const hh = (B - Tp) + "px";
        if (c.style.height !== hh) c.style.height = hh;
      } else if (c.style.display !== "none") c.style.display = "none";
      dots = dots || [];
      while (this.dotEls.length < dots.length) this.dotEls.push(T.el("div", { "class": "tsv-dot" }, this.box));
      for (let i = 0; i < this.dotEls.length; i++) {
        const el = this.dotEls[i], d = dots[i];
        const ok = d && isFinite(d.x) && isFinite(d.y);
        const dx = ok ? this.xpix(d.x) : NaN, dy = ok ? this.ypix(d.y) : NaN;
        if (!ok || dx < L - 4 || dx > R + 4 || dy < Tp - 4 || dy > B + 4) {
          if (el.style.display !== "none") el.style.display = "none";
          continue;
        }
        const r = d.r || 4;
        const st = el.style;
        if (st.display) st.display = "";
        const size = 2 * r + "px";
        if (st.width !== size) { st.width = size; st.height = size; }
        const bg = d.ring ? "transparent" : d.color, bd = d.ring ? "2px solid " + d.color : "1px solid #fff";
        if (el.dataset.c !== bg + bd) { st.background = bg; st.border = bd; el.dataset.c = bg + bd; }
        const tr = "translate(" + (dx - r).toFixed(1) + "px," + (dy - r).toFixed(1) + "px)";
        if (st.transform !== tr) st.transform = tr;
      }
    }
  }
  T.Chart = Chart;
  T.chartMargins = M;
})(window.__tsv);
