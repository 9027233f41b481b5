/* Tail-sitter viewer overlay: the plots dock (timeline with flight phases, charts, signal picker).
 *
 * Docked at the bottom of the 3D area; the 3D view is framed in what it leaves free.  Any column
 * of any loaded run can be plotted, several per chart, in the units of the signal table; runs are
 * overlaid (further runs in a lighter shade of the same colour), a setpoint ``ref_X`` is drawn
 * dashed in the colour of X.  Click or drag on a chart or on the timeline to seek; the mouse wheel
 * zooms the time axis of every chart, a double click resets it.
 */
(function (T) {
  "use strict";

  const PALETTE = ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf"];
  const HEAD = 28;

  T.lighten = function (hex, f) {
    const n = parseInt(hex.slice(1), 16);
    const c = [(n >> 16) & 255, (n >> 8) & 255, n & 255].map(function (v) { return Math.round(v + (255 - v) * f); });
    return "#" + c.map(function (v) { return v.toString(16).padStart(2, "0"); }).join("");
  };
  T.palette = PALETTE;

  function refOf(name) { return name.slice(0, 4) === "ref_" ? name.slice(4) : null; }

  class Dock {
    constructor() {
      this.el = T.el("div", { "class": "tsv-dock", id: "tsv-dock" }, T.layer);
      this.resizer = T.el("div", { "class": "tsv-dock-resize", title: "Drag to resize the plots" }, this.el);
      this.head = T.el("div", { "class": "tsv-dock-head" }, this.el);
      this.tabs = T.el("div", { "class": "tsv-tabs" }, this.head);
      this.runsBox = T.el("div", { "class": "tsv-runs" }, this.head);
      this.timeText = T.el("div", { "class": "tsv-time", id: "tsv-time" }, this.head);
      this.buttons = T.el("div", { "class": "tsv-buttons" }, this.head);
      this.timeline = T.el("canvas", { "class": "tsv-timeline", id: "tsv-timeline",
                                       title: "Flight phases; click or drag to seek" }, this.el);
      this.flightPane = T.el("div", { "class": "tsv-pane tsv-grid", id: "tsv-flight-pane" }, this.el);
      this.envPane = T.el("div", { "class": "tsv-pane", id: "tsv-envelope-pane" }, this.el);
      this.frac = 0.38;
      this.mode = "normal";  // normal | collapsed | maximized | hidden
      this.tab = "flight";
      this.xr = null;
      this.cards = [];
      this.lastText = 0;
      const self = this;
      const btn = function (label, title, fn, id) {
        return T.el("button", { "class": "tsv-btn", text: label, title: title, id: id, onclick: fn }, self.buttons);
      };
      btn("+ chart", "Add a chart", function () { self.addChart([]); }, "tsv-add-chart");
      btn("\u21ba", "Reset the time zoom (or double-click a chart)", function () { self.zoom(null, null); });
      this.maxBtn = btn("\u25a1", "Maximise the plots", function () { self.setMode(self.mode === "maximized" ? "normal" : "maximized"); }, "tsv-max");
      this.colBtn = btn("\u2013", "Collapse the plots", function () { self.setMode(self.mode === "collapsed" ? "normal" : "collapsed"); }, "tsv-collapse");
      const help = btn("?", "", function () {}, "tsv-help");
      help.title = "Keyboard: " + T.keys.map(function (k) { return k[0] + " " + k[1]; }).join("; ");
      this.initResize();
      this.initTimeline();
      T.on("time", function (c) { self.onTime(c); });
      T.on("layout", function () { self.layout(); });
      T.on("append", function () { self.appended = true; });
      T.on("frame", function (now) { self.onFrame(now); });
    }

    /* --- geometry --------------------------------------------------------------------------- */
    occludedHeight() {
      if (this.mode === "hidden") return 0;
      if (this.mode === "collapsed") return HEAD + 24;
      if (this.mode === "maximized") return T.area.height;
      return Math.round(Math.max(140, this.frac * T.area.height));
    }
    setMode(m) {
      this.mode = m;
      this.el.style.display = m === "hidden" ? "none" : "";
      this.maxBtn.textContent = m === "maximized" ? "\u2750" : "\u25a1";
      this.colBtn.textContent = m === "collapsed" ? "\u25b4" : "\u2013";
      this.layout();
      T.updateLayout();
      T.emit("occluded", this.occludedHeight());
      if (window.__viserMutable) window.__viserMutable.requestRender();
    }
    toggle() { this.setMode(this.mode === "hidden" ? "normal" : "hidden"); }
    layout() {
      const h = this.occludedHeight();
      this.el.style.height = h + "px";
      const body = this.mode === "collapsed" || this.mode === "hidden" ? "none" : "";
      this.flightPane.style.display = this.tab === "flight" ? body : "none";
      this.envPane.style.display = this.tab === "envelope" ? body : "none";
      const n = this.cards.length;
      const cols = n <= 2 ? Math.max(1, n) : Math.ceil(n / 2);
      this.flightPane.style.gridTemplateColumns = "repeat(" + cols + ", minmax(0, 1fr))";
      this.flightPane.style.gridTemplateRows = "repeat(" + Math.max(1, Math.ceil(n / cols)) + ", minmax(0, 1fr))";
      for (const c of this.cards) c.chart.dirty = true;
      this.redrawSoon = true;
    }
    initResize() {
      const self = this;
      let y0 = 0, f0 = 0, on = false;
      this.resizer.addEventListener("pointerdown", function (e) {
        on = true; y0 = e.clientY; f0 = self.frac; self.resizer.setPointerCapture(e.pointerId); e.preventDefault();
      });
      this.resizer.addEventListener("pointermove", function (e) {
        if (!on || !T.area.height) return;
        self.frac = Math.min(0.85, Math.max(0.15, f0 + (y0 - e.clientY) / T.area.height));
        if (self.mode !== "normal") self.mode = "normal";
        self.layout();
        T.updateLayout();
        T.emit("occluded", self.occludedHeight());
        if (window.__viserMutable) window.__viserMutable.requestRender();
      });
      this.resizer.addEventListener("pointerup", function () { on = false; });
    }

    /* --- data ------------------------------------------------------------------------------- */
    storageKey() {
      return "tsv-charts:" + T.data.runs.map(function (r) { return r.name; }).join("|");
    }
    rebuild() {
      const d = T.data;
      this.tabs.textContent = "";
      const self = this;
      const tab = function (key, label) {
        const b = T.el("button", { "class": "tsv-tab" + (self.tab === key ? " on" : ""), text: label, id: "tsv-tab-" + key,
                                   onclick: function () { self.showTab(key); } }, self.tabs);
        return b;
      };
      tab("flight", "Flight");
      if (d.envelope) tab("envelope", "Envelope");
      else if (this.tab === "envelope") this.tab = "flight";
      this.runsBox.textContent = "";
      for (const r of d.runs) {
        const s = T.el("span", { "class": "tsv-run", title: r.name }, this.runsBox);
        T.el("i", { style: "background:" + r.color }, s);
        T.el("span", { text: r.name }, s);
      }
      let specs = null;
      try { specs = JSON.parse(sessionStorage.getItem(this.storageKey()) || "null"); } catch (e) { specs = null; }
      if (!Array.isArray(specs)) specs = d.charts;
      specs = specs.map(function (l) { return l.filter(function (n) { return d.signals[n]; }); });
      this.flightPane.textContent = "";
      this.cards = [];
      for (const l of specs) this.addChart(l, true);
      this.save();
      if (T.envelope) T.envelope.rebuild(this.envPane);
      this.layout();
      this.drawTimeline();
    }
    save() {
      try { sessionStorage.setItem(this.storageKey(), JSON.stringify(this.cards.map(function (c) { return c.signals; }))); }
      catch (e) { /* storage full or disabled: keep the layout for this page only */ }
    }
    showTab(key) {
      this.tab = key;
      for (const b of this.tabs.children) b.classList.toggle("on", b.id === "tsv-tab-" + key);
      if (this.mode === "collapsed" || this.mode === "hidden") this.setMode("normal");
      this.layout();
      T.dirty = true;
    }

    addChart(signals, quiet) {
      const self = this;
      const card = { signals: signals.slice() };
      card.el = T.el("div", { "class": "tsv-card" }, this.flightPane);
      card.head = T.el("div", { "class": "tsv-card-head" }, card.el);
      card.chart = new T.Chart(card.el, {
        onPick: function (x, final) { T.seek(x, final); },
        onZoom: function (a, b) { self.zoom(a, b); },
        xFixed: null,
      });
      card.chart.box.classList.add("tsv-chart-flight");
      this.cards.push(card);
      this.fillCard(card);
      if (!quiet) { this.save(); this.layout(); }
      return card;
    }
    removeChart(card) {
      card.el.remove();
      this.cards = this.cards.filter(function (c) { return c !== card; });
      this.save();
      this.layout();
    }
    colorOf(card, name) {
      const r = refOf(name);
      const base = r !== null && card.signals.indexOf(r) >= 0 ? r : name;
      const plain = card.signals.filter(function (n) { return !(refOf(n) !== null && card.signals.indexOf(refOf(n)) >= 0); });
      const i = Math.max(0, plain.indexOf(base));
      return PALETTE[i % PALETTE.length];
    }
    fillCard(card) {
      const d = T.data, self = this;
      card.head.textContent = "";
      card.chips = {};
      for (const name of card.signals) {
        const s = d.signals[name];
        const col = this.colorOf(card, name);
        const isRef = refOf(name) !== null;
        const chip = T.el("span", { "class": "tsv-chip" + (isRef ? " ref" : ""), title: (s && s.desc) || name }, card.head);
        T.el("i", { style: (isRef ? "border-top:2px dashed " : "background:") + col }, chip);
        T.el("span", { text: name + (s && s.unit ? " [" + s.unit + "]" : "") }, chip);
        card.chips[name] = T.el("b", { text: "" }, chip);
        const ref = "ref_" + name;
        if (!isRef && d.signals[ref] && card.signals.indexOf(ref) < 0) {
          T.el("a", { "class": "tsv-addref", text: "+ref", title: "Add the setpoint " + ref,
                      onclick: function () { card.signals.push(ref); self.fillCard(card); self.save(); } }, chip);
        }
        T.el("a", { "class": "tsv-x", text: "\u00d7", title: "Remove " + name,
                    onclick: function () { card.signals = card.signals.filter(function (n) { return n !== name; });
                                           self.fillCard(card); self.save(); } }, chip);
      }
      T.el("button", { "class": "tsv-btn tsv-pick", text: "+ signal", title: "Plot another signal in this chart",
                       onclick: function (e) { self.openPicker(card, e.currentTarget); } }, card.head);
      T.el("a", { "class": "tsv-x tsv-close", text: "\u00d7", title: "Close this chart",
                  onclick: function () { self.removeChart(card); } }, card.head);
      this.buildSeries(card);
    }
    buildSeries(card) {
      const d = T.data, series = [];
      for (const name of card.signals) {
        const s = d.signals[name];
        if (!s) continue;
        const col = this.colorOf(card, name);
        const isRef = refOf(name) !== null;
        for (const r of d.runs) {
          if (!r.cols[name]) continue;
          series.push({ x: r.t, y: r.cols[name], k: s.k, name: name, run: r.index,
                        color: r.index === 0 ? col : T.lighten(col, 0.45),
                        width: isRef ? 1.3 : (r.index === 0 ? 1.7 : 1.4), dash: isRef ? [5, 3] : [] });
        }
      }
      card.chart.setSeries(series);
      card.chart.setBands(this.bands());
      card.chart.setXRange(this.xr || [d.t0, d.t1]);
      card.chart.dirty = true;
      this.redrawSoon = true;
    }
    bands() {
      const out = [];
      const r = T.data.runs[0];
      for (const p of r.phases) out.push({ x0: p[0], x1: p[1], color: (T.data.phase_colors[p[2]] || "#eeeeee") + "55" });
      return out;
    }
    zoom(a, b) {
      const d = T.data;
      if (a === null || b === null || !(b > a)) this.xr = null;
      else this.xr = [Math.max(d.t0, a), Math.min(d.t1, b)];
      if (this.xr && this.xr[1] - this.xr[0] < 1e-3) this.xr = null;
      for (const c of this.cards) c.chart.setXRange(this.xr || [d.t0, d.t1]);
      this.redrawSoon = true;
    }

    /* --- signal picker ---------------------------------------------------------------------- */
    openPicker(card, anchor) {
      this.closePicker();
      const d = T.data, self = this;
      const pk = T.el("div", { "class": "tsv-picker", id: "tsv-picker" }, T.layer);
      const search = T.el("input", { "class": "tsv-search", placeholder: "Search signals (name, unit, description)" }, pk);
      const list = T.el("div", { "class": "tsv-list" }, pk);
      const fill = function () {
        const q = search.value.trim().toLowerCase();
        list.textContent = "";
        for (const g of d.groups) {
          const names = Object.keys(d.signals).filter(function (n) {
            const s = d.signals[n];
            return s.group === g && (!q || (n + " " + s.unit + " " + s.desc).toLowerCase().indexOf(q) >= 0);
          }).sort();
          if (!names.length) continue;
          T.el("div", { "class": "tsv-group", text: g }, list);
          for (const n of names) {
            const s = d.signals[n];
            const on = card.signals.indexOf(n) >= 0;
            const it = T.el("div", { "class": "tsv-item" + (on ? " on" : ""), "data-signal": n, title: s.desc || n,
                                     onclick: function () {
                                       if (card.signals.indexOf(n) >= 0) card.signals = card.signals.filter(function (x) { return x !== n; });
                                       else card.signals.push(n);
                                       self.fillCard(card); self.save(); fill();
                                     } }, list);
            T.el("span", { "class": "tsv-check", text: on ? "\u2611" : "\u2610" }, it);
            T.el("span", { "class": "tsv-name", text: n }, it);
            T.el("span", { "class": "tsv-unit", text: s.unit || "" }, it);
            T.el("span", { "class": "tsv-desc", text: s.desc || "" }, it);
          }
        }
      };
      search.addEventListener("input", fill);
      search.addEventListener("keydown", function (e) { if (e.key === "Escape") self.closePicker(); e.stopPropagation(); });
      fill();
      const r = anchor.getBoundingClientRect(), a = T.area;
      const w = Math.min(460, a.width - 20);
      pk.style.width = w + "px";
      pk.style.left = Math.max(10, Math.min(r.left - a.left, a.width - w - 10)) + "px";
      pk.style.bottom = Math.max(10, a.height - (r.top - a.top) + 4) + "px";
      this.picker = pk;
      setTimeout(function () { search.focus(); }, 0);
      this.pickerAway = function (e) { if (!pk.contains(e.target) && e.target !== anchor) self.closePicker(); };
      document.addEventListener("pointerdown", this.pickerAway, true);
    }
    closePicker() {
      if (this.picker) { this.picker.remove(); this.picker = null; }
      if (this.pickerAway) { document.removeEventListener("pointerdown", this.pickerAway, true); this.pickerAway = null; }
    }

    /* --- timeline --------------------------------------------------------------------------- */
    initTimeline() {
      const self = this, tl = this.timeline;
      let on = false;
      const pick = function (e, final) {
        const r = tl.getBoundingClientRect();
        const M = T.chartMargins;
        const [x0, x1] = self.xr || [T.data.t0, T.data.t1];
        T.seek(x0 + (e.clientX - r.left - M.left) / (r.width - M.left - M.right) * (x1 - x0), final);
      };
      tl.addEventListener("pointerdown", function (e) { on = true; tl.setPointerCapture(e.pointerId); pick(e, false); });
      tl.addEventListener("pointermove", function (e) { if (on) pick(e, false); });
      tl.addEventListener("pointerup", function (e) { if (on) { on = false; pick(e, true); } });
    }
    drawTimeline(t) {
      const d = T.data, tl = this.timeline;
      const r = tl.getBoundingClientRect();
      const w = Math.max(10, Math.floor(r.width)), rows = d.runs.filter(function (x) { return x.phases.length; }).length || 1;
      const h = Math.max(16, rows * 14 + 4);
      const dpr = window.devicePixelRatio || 1;
      const M = T.chartMargins;
      const [x0, x1] = this.xr || [d.t0, d.t1];
      const px = function (x) { return M.left + (x - x0) / (x1 - x0) * (w - M.left - M.right); };
      const key = [w, h, x0, x1, d.t1, d.runs.length, d.runs.map(function (x) { return x.phases.length; }).join()].join();
      if (key !== this.tlKey) {  // the phases: drawn again only when they or the size change
        this.tlKey = key;
        tl.width = Math.round(w * dpr); tl.height = Math.round(h * dpr); tl.style.height = h + "px";
        const ctx = tl.getContext("2d");
        ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
        ctx.clearRect(0, 0, w, h);
        ctx.font = "10px sans-serif"; ctx.textBaseline = "middle";
        let row = 0;
        for (const run of d.runs) {
          if (!run.phases.length && !(row === 0 && run === d.runs[d.runs.length - 1])) continue;
          const y = 2 + row * 14;
          ctx.fillStyle = "#f1f3f5"; ctx.fillRect(M.left, y, w - M.left - M.right, 12);
          for (const p of run.phases) {
            const a = Math.max(M.left, px(p[0])), b = Math.min(w - M.right, px(p[1]));
            if (b <= a) continue;
            ctx.fillStyle = d.phase_colors[p[2]] || "#ddd";
            ctx.fillRect(a, y, b - a, 12);
            ctx.fillStyle = "#333"; ctx.textAlign = "left";
            if (b - a > ctx.measureText(p[3]).width + 6) ctx.fillText(p[3], a + 3, y + 6.5);
          }
          ctx.fillStyle = run.color; ctx.fillRect(M.left - 8, y + 2, 5, 8);
          row++;
        }
      }
      if (!this.tlCursor) {
        this.tlCursor = T.el("div", { "class": "tsv-cursor tsv-tl-cursor" }, this.el);
      }
      const c = this.tlCursor;
      if (t !== undefined && isFinite(t)) {
        const tr = "translate(" + Math.round(px(t)) + "px," + (tl.offsetTop) + "px)";
        if (c.style.transform !== tr) c.style.transform = tr;
        const hh = h + "px";
        if (c.style.height !== hh) c.style.height = hh;
        if (c.style.display) c.style.display = "";
      } else if (c.style.display !== "none") c.style.display = "none";
    }

    /* --- per frame -------------------------------------------------------------------------- */
    onTime(c) {
      this.t = c.t;
      const hidden = this.mode === "collapsed" || this.mode === "hidden";
      if (!hidden && this.tab === "flight") for (const card of this.cards) this.drawCursor(card, c.t);
      this.drawTimeline(c.t);
      const now = performance.now();
      if (!c.playing || now - this.lastText > 200) { this.lastText = now; this.updateText(c); }  // 5 Hz while playing
    }
    drawCursor(card, t) {
      const r0 = T.data.runs[0];
      const br = T.bracket(r0, t);
      const dots = [];
      for (const name of card.signals) {
        if (!r0.cols[name]) continue;
        dots.push({ x: t, y: T.display(r0, name, t, br), color: this.colorOf(card, name), r: 3 });
      }
      card.chart.drawTop(t, dots);
    }
    updateText(c) {
      const d = T.data;
      const speed = d.speeds ? d.speeds[(c.flags >> 2) & 15] : null;
      const ph = T.phaseAt(d.runs[0], c.t);
      this.timeText.textContent = "t = " + T.fmt(c.t, 2) + " / " + T.fmt(d.t1, 2) + " s" +
        (ph ? "  \u00b7 " + ph[3] : "") + (c.live ? "  \u00b7 LIVE" : "") +
        (speed !== null && speed !== undefined ? "  " + (c.playing ? "\u25b6" : "\u2759\u2759") + " x" + speed : "");
      if (this.tab !== "flight") return;
      const r0 = d.runs[0], br = T.bracket(r0, c.t);
      for (const card of this.cards) for (const name in card.chips) {
        const s = d.signals[name];
        const v = T.display(r0, name, c.t, br);
        card.chips[name].textContent = isFinite(v) ? " " + T.fmt(v, Math.abs(v) >= 100 ? 0 : Math.abs(v) >= 10 ? 1 : 2) : "";
        if (!s) continue;
      }
    }
    onFrame(now) {
      if (this.appended && (!this.lastAppendDraw || now - this.lastAppendDraw > 300)) {
        this.appended = false; this.lastAppendDraw = now;
        for (const c of this.cards) this.buildSeries(c);
        if (T.envelope) T.envelope.dataChanged();
      }
      if (!this.redrawSoon) return;
      this.redrawSoon = false;
      const hidden = this.mode === "collapsed" || this.mode === "hidden";
      if (hidden) return;
      if (this.tab === "flight") {
        for (const c of this.cards) { c.chart.draw(); if (this.t !== undefined) this.drawCursor(c, this.t); }
      } else if (T.envelope) T.envelope.draw();
      this.drawTimeline(this.t);
    }
  }

  T.on("data", function () {
    if (!T.dock) T.dock = new Dock();
    T.dock.rebuild();
  });
})(window.__tsv);
