/* Tail-sitter viewer overlay: the trim envelope (paper Fig. 11) linked to the flight.
 *
 * Three charts against the pitch theta (or the angle of attack alpha): airspeed, propeller speed
 * (rpm) and elevon deflection (deg) of every phi-trim point, one curve per branch; the limits
 * omega_max and +-delta_max as dashed red lines; trim points beyond them marked with a red cross.
 * On top: each flight's trace in the same plane (pitch or alpha, airspeed, mean |omega|, mean
 * delta) and its operating point at the current time, so one sees where the flight leaves the trim
 * manifold; the trim point chosen in the GUI is ringed.  A click picks the nearest trim point.
 */
(function (T) {
  "use strict";

  const D = 180 / Math.PI;
  const BRANCH_COLORS = ["#222222", "#8c8c8c", "#b07aa1", "#9c755f"];
  const CHARTS = [
    ["airspeed", "airspeed [m/s]"],
    ["omega_rpm", "propeller speed |\u03c9| [rpm]"],
    ["delta_deg", "elevon \u03b4 [deg]"],
  ];

  class EnvelopeView {
    constructor() { this.x = "theta"; this.cards = []; }

    rebuild(pane) {
      this.pane = pane;
      pane.textContent = "";
      const e = T.data.envelope;
      if (!e) return;
      const self = this;
      const head = T.el("div", { "class": "tsv-env-head" }, pane);
      T.el("span", { text: "Trim envelope " + e.name + ": " + e.theta.length + " points; x axis " }, head);
      for (const [k, lab] of [["theta", "pitch \u03b8"], ["alpha", "angle of attack \u03b1"]]) {
        T.el("button", { "class": "tsv-btn" + (self.x === k ? " on" : ""), text: lab, id: "tsv-env-x-" + k,
                         onclick: function () { self.x = k; self.rebuild(pane); T.dirty = true; } }, head);
      }
      T.el("span", { "class": "tsv-env-legend",
                     text: "\u2014 trim curve   \u00d7 beyond limits   - - limits   \u25cf flight now   \u25cb chosen trim point" }, head);
      const grid = T.el("div", { "class": "tsv-grid tsv-env-grid" }, pane);
      grid.style.gridTemplateColumns = "repeat(3, minmax(0, 1fr))";
      grid.style.gridTemplateRows = "minmax(0, 1fr)";
      this.cards = CHARTS.map(function (spec) {
        const card = { key: spec[0] };
        card.el = T.el("div", { "class": "tsv-card" }, grid);
        T.el("div", { "class": "tsv-card-head", text: spec[1] + " vs " + (self.x === "theta" ? "\u03b8" : "\u03b1") + " [deg]" }, card.el);
        card.chart = new T.Chart(card.el, { xSorted: false, onPick: function (x, final) { if (final) self.pick(x); } });
        card.chart.box.classList.add("tsv-chart-envelope");
        card.chart.box.setAttribute("data-env", spec[0]);
        return card;
      });
      this.dataChanged();
    }

    xs() { return this.x === "theta" ? T.data.envelope.theta : T.data.envelope.alpha; }

    /* the flight traces (x, y per chart) of every run */
    traces(run) {
      const c = run.cols, n = run.t.length;
      const xcol = this.x === "theta" ? c.pitch : c.alpha;
      if (!xcol || !c.airspeed) return null;
      const step = Math.max(1, Math.floor(n / 2000));
      const m = Math.ceil(n / step);
      const x = new Float64Array(m), V = new Float32Array(m), W = new Float32Array(m), Dl = new Float32Array(m);
      const rpm = 60 / (2 * Math.PI);
      for (let i = 0, j = 0; i < n; i += step, j++) {
        x[j] = xcol[i] * D;
        V[j] = c.airspeed[i];
        W[j] = c.omega1 && c.omega2 ? 0.5 * (Math.abs(c.omega1[i]) + Math.abs(c.omega2[i])) * rpm : NaN;
        Dl[j] = c.delta1 && c.delta2 ? 0.5 * (c.delta1[i] + c.delta2[i]) * D : NaN;
      }
      return { x: x, airspeed: V, omega_rpm: W, delta_deg: Dl };
    }

    dataChanged() {
      const e = T.data.envelope;
      if (!e || !this.cards.length) return;
      const xs = this.xs();
      const branches = [];
      for (const b of e.branch) if (branches.indexOf(b) < 0) branches.push(b);
      const traces = T.data.runs.map(this.traces, this);
      for (const card of this.cards) {
        const series = [];
        branches.forEach(function (b, bi) {
          const idx = [];
          for (let i = 0; i < xs.length; i++) if (e.branch[i] === b) idx.push(i);
          idx.sort(function (i, j) { return xs[i] - xs[j]; });
          series.push({ x: Float64Array.from(idx.map(function (i) { return xs[i]; })),
                        y: Float32Array.from(idx.map(function (i) { return e[card.key][i]; })),
                        color: BRANCH_COLORS[bi % BRANCH_COLORS.length], width: 2, name: "branch " + b });
        });
        T.data.runs.forEach(function (r, i) {
          const tr = traces[i];
          if (!tr) return;
          series.push({ x: tr.x, y: tr[card.key], color: r.color, width: 1.2, dash: [], name: r.name, noRange: false });
        });
        card.chart.setSeries(series);
        const marks = [];
        if (e.within) {
          let count = 0;
          for (let i = 0; i < xs.length; i++) if (!e.within[i]) count++;
          const every = Math.max(1, Math.ceil(count / 120));
          let k = 0;
          for (let i = 0; i < xs.length; i++) if (!e.within[i] && (k++ % every === 0)) marks.push({ x: xs[i], y: e[card.key][i], color: "#e02020" });
        }
        card.chart.setMarkers(marks);
        const hl = [];
        if (card.key === "omega_rpm" && e.omega_max_rpm) hl.push({ y: e.omega_max_rpm, color: "#e02020", label: "\u03c9_max " + T.fmt(e.omega_max_rpm, 0) + " rpm", inRange: true });
        if (card.key === "delta_deg" && e.delta_max_deg) {
          hl.push({ y: e.delta_max_deg, color: "#e02020", label: "+\u03b4_max", inRange: true });
          hl.push({ y: -e.delta_max_deg, color: "#e02020", label: "\u2212\u03b4_max", inRange: true });
        }
        card.chart.setHLines(hl);
        // x range: the trim curves (0..90 deg), widened to the flight's traces
        let lo = Infinity, hi = -Infinity;
        for (let i = 0; i < xs.length; i++) { lo = Math.min(lo, xs[i]); hi = Math.max(hi, xs[i]); }
        for (const tr of traces) if (tr) for (let i = 0; i < tr.x.length; i++) { if (tr.x[i] < lo) lo = tr.x[i]; if (tr.x[i] > hi) hi = tr.x[i]; }
        const pad = 0.03 * (hi - lo || 1);
        card.chart.setXRange([lo - pad, hi + pad]);
      }
      if (T.dock) T.dock.redrawSoon = true;
    }

    draw() { for (const c of this.cards) c.chart.draw(); this.update(T.last || T.clock()); }

    update(c) {
      if (!this.cards.length || !T.dock || T.dock.tab !== "envelope") return;
      const e = T.data.envelope, xs = this.xs();
      const rpm = 60 / (2 * Math.PI);
      for (const card of this.cards) {
        const dots = [];
        if (c.trim >= 0 && c.trim < xs.length) dots.push({ x: xs[c.trim], y: e[card.key][c.trim], color: "#000", r: 6, ring: true });
        for (const r of T.data.runs) {
          const br = T.bracket(r, c.t);
          const xv = T.value(r, this.x === "theta" ? "pitch" : "alpha", c.t, br) * D;
          let yv;
          if (card.key === "airspeed") yv = T.value(r, "airspeed", c.t, br);
          else if (card.key === "omega_rpm") yv = 0.5 * (Math.abs(T.value(r, "omega1", c.t, br)) + Math.abs(T.value(r, "omega2", c.t, br))) * rpm;
          else yv = 0.5 * (T.value(r, "delta1", c.t, br) + T.value(r, "delta2", c.t, br)) * D;
          dots.push({ x: xv, y: yv, color: r.color, r: 5 });
        }
        card.chart.drawTop(null, dots);
      }
    }

    pick(x) {
      const xs = this.xs();
      let best = -1, bd = Infinity;
      for (let i = 0; i < xs.length; i++) { const dd = Math.abs(xs[i] - x); if (dd < bd) { bd = dd; best = i; } }
      if (best >= 0) T.cmd("trim " + best);
    }
  }

  T.envelope = new EnvelopeView();
  T.on("time", function (c) { T.envelope.update(c); });
})(window.__tsv);
