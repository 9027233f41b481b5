/* Tail-sitter viewer overlay: HUD (attitude, heading, air data) and readouts.
 *
 * Everything is computed from the quaternion, never from the Euler columns, which degenerate at
 * pitch 90 deg (hover):
 *   nose elevation  theta_n = asin(b1 . up)             (90 deg in hover, continuous)
 *   heading         azimuth of the nose b1 when |theta_n| <= 60 deg, of the belly b3 (hover frame
 *                   yaw) when |theta_n| >= 75 deg, blended between: where the vehicle flies;
 *                   the same angle through a wings-level transition (viewer/cameras.py)
 *   attitude ball   ZYX angles of the wing frame (b1, b2, b3) when theta_n <= 45 deg, of the hover
 *                   frame (b3, b2, -b1: "nose" = belly, thrust axis up) above, as a multicopter
 *                   display does in hover; the frame in use is written on the ball.
 * The side view (longitudinal plane b1-b3 seen from the left wing) shows the nose, the velocity,
 * the air velocity and the thrust against the weight, with theta_n, the flight-path angle gamma
 * and alpha.
 */
(function (T) {
  "use strict";

  const D = 180 / Math.PI;
  const S = T.svg;
  /* DOM writes only when the value changed: an unchanged SVG is not repainted */
  function setA(el, k, v) { v = String(v); if (el.getAttribute(k) !== v) el.setAttribute(k, v); }
  function setT(el, v) { if (el.textContent !== v) el.textContent = v; }

  function attitude(run, t, br) {
    let w = T.value(run, "quat_w", t, br), x = T.value(run, "quat_x", t, br),
        y = T.value(run, "quat_y", t, br), z = T.value(run, "quat_z", t, br);
    const n = Math.hypot(w, x, y, z) || 1;
    w /= n; x /= n; y /= n; z /= n;
    // columns of the body -> NED rotation: b1, b2, b3 as [n, e, d]
    const b1 = [1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)];
    const b2 = [2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x)];
    const b3 = [2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)];
    const clamp = function (v) { return Math.max(-1, Math.min(1, v)); };
    const elev = Math.asin(clamp(-b1[2])) * D;
    const hover = elev > 45;
    const a = { b1: b1, b2: b2, b3: b3, elev: elev, hover: hover };
    if (hover) {
      a.pitch = Math.asin(clamp(-b3[2])) * D;
      a.roll = Math.atan2(b2[2], -b1[2]) * D;
    } else {
      a.pitch = elev;
      a.roll = Math.atan2(b2[2], b3[2]) * D;
    }
    const ae = Math.abs(elev);
    let bl = Math.min(1, Math.max(0, (ae - 60) / 15));
    bl = bl * bl * (3 - 2 * bl);
    const sg = elev >= 0 ? 1 : -1;
    const hov = Math.atan2(sg * b3[1], sg * b3[0]);
    let hd = hov;
    if (Math.hypot(b1[0], b1[1]) > 1e-9) {
      const wing = Math.atan2(b1[1], b1[0]);
      hd = wing + bl * Math.atan2(Math.sin(hov - wing), Math.cos(hov - wing));
    }
    hd *= D;
    hd = ((hd % 360) + 360) % 360;
    a.heading = hd;
    return a;
  }
  T.attitude = attitude;

  /* The state of a run at t that the HUD and the readouts show (display units). */
  T.flightState = function (run, t) {
    const br = T.bracket(run, t);
    const has = function (c) { return !!run.cols[c]; };
    const v = function (c) { return T.value(run, c, t, br); };
    const a = has("quat_w") ? attitude(run, t, br) : null;
    const st = { att: a, t: t };
    st.airspeed = v("airspeed");
    st.alpha = v("alpha") * D;
    st.beta = v("beta") * D;
    st.height = has("height") ? v("height") : T.data.ground_d - v("pos_d");
    st.vs = -v("vel_d");
    st.refAirspeed = v("ref_airspeed");
    st.refHeight = v("ref_height");
    st.omega1 = T.display(run, "omega1", t, br);
    st.omega2 = T.display(run, "omega2", t, br);
    st.delta1 = T.display(run, "delta1", t, br);
    st.delta2 = T.display(run, "delta2", t, br);
    st.thrust = v("thrust1") + v("thrust2");
    st.vel = [v("vel_n"), v("vel_e"), v("vel_d")];
    st.wind = has("wind_n") ? [v("wind_n"), v("wind_e"), v("wind_d")] : [0, 0, 0];
    const ph = T.phaseAt(run, t);
    st.phase = ph ? ph[3] : null;
    return st;
  };

  /* Trim of the primary branch at airspeed V (theta, omega rpm, delta deg) by interpolation. */
  T.trimAt = function (V) {
    const e = T.data.envelope;
    if (!e || !isFinite(V)) return null;
    if (!e._main) {
      let imax = 0;
      for (let i = 0; i < e.theta.length; i++) if (e.theta[i] > e.theta[imax]) imax = i;
      const b = e.branch[imax];
      const idx = [];
      for (let i = 0; i < e.theta.length; i++) if (e.branch[i] === b) idx.push(i);
      idx.sort(function (i, j) { return e.airspeed[i] - e.airspeed[j]; });
      e._main = idx;
    }
    const idx = e._main;
    if (!idx.length || V < e.airspeed[idx[0]] || V > e.airspeed[idx[idx.length - 1]]) return null;
    let k = 0;
    while (k < idx.length - 2 && e.airspeed[idx[k + 1]] < V) k++;
    const i = idx[k], j = idx[k + 1] === undefined ? i : idx[k + 1];
    const dv = e.airspeed[j] - e.airspeed[i];
    const s = dv > 0 ? (V - e.airspeed[i]) / dv : 0;
    const L = function (a) { return a[i] + s * (a[j] - a[i]); };
    return { theta: L(e.theta), omega: L(e.omega_rpm), delta: L(e.delta_deg) };
  };

  class Hud {
    constructor() {
      this.visible = true;
      this.box = T.el("div", { "class": "tsv-hud", id: "tsv-hud" }, T.layer);
      this.pfd = S("svg", { width: 250, height: 222, viewBox: "0 0 250 222", "class": "tsv-pfd", id: "tsv-pfd" }, this.box);
      this.side = S("svg", { width: 150, height: 222, viewBox: "0 0 150 222", "class": "tsv-side", id: "tsv-side" }, this.box);
      this.table = T.el("div", { "class": "tsv-readouts", id: "tsv-readouts" }, T.layer);
      this.buildPfd();
      this.buildSide();
      const self = this;
      T.on("time", function (c) { self.update(c.t); });
      T.on("layout", function () { self.place(); });
      T.on("occluded", function () { self.place(); });
      this.lastTable = 0;
    }
    toggle() { this.visible = !this.visible; this.box.style.display = this.visible ? "" : "none"; this.table.style.display = this.box.style.display; }
    place() {
      this.box.style.bottom = (T.occluded() + 8) + "px";
      const free = T.area.height - T.occluded();
      this.box.style.visibility = free > 180 ? "visible" : "hidden";
      this.table.style.maxHeight = Math.max(60, free - (free > 180 ? 230 : 16)) + "px";
    }

    buildPfd() {
      const g = this.pfd;
      const defs = S("defs", {}, g);
      const cp = S("clipPath", { id: "tsv-adi-clip" }, defs);
      S("circle", { cx: 125, cy: 108, r: 70 }, cp);
      const cp2 = S("clipPath", { id: "tsv-hdg-clip" }, defs);
      S("rect", { x: 55, y: 2, width: 140, height: 22 }, cp2);
      S("rect", { x: 0, y: 0, width: 250, height: 222, rx: 8, fill: "rgba(20,24,32,0.55)" }, g);
      const clip = S("g", { "clip-path": "url(#tsv-adi-clip)" }, g);
      this.ball = S("g", {}, clip);
      S("rect", { x: -300, y: -600, width: 600, height: 600, fill: "#3b7dd8" }, this.ball);
      S("rect", { x: -300, y: 0, width: 600, height: 600, fill: "#8a5a2b" }, this.ball);
      S("line", { x1: -300, y1: 0, x2: 300, y2: 0, stroke: "#fff", "stroke-width": 1.5 }, this.ball);
      this.ppd = 2.0;  // px per degree of pitch
      let ladder = "";
      for (let p = -90; p <= 90; p += 10) {
        if (p === 0) continue;
        const y = -p * this.ppd, w = p % 30 === 0 ? 26 : 14;
        ladder += "M" + (-w) + "," + y + "H" + w;
      }
      S("path", { d: ladder, stroke: "#fff", "stroke-width": 1, fill: "none" }, this.ball);
      for (let p = -90; p <= 90; p += 30) {
        if (p === 0) continue;
        const y = -p * this.ppd, w = 26;
        {
          S("text", { x: w + 3, y: y + 3, fill: "#fff", "font-size": 9, text: String(Math.abs(p)) }, this.ball);
          S("text", { x: -w - 3, y: y + 3, fill: "#fff", "font-size": 9, "text-anchor": "end", text: String(Math.abs(p)) }, this.ball);
        }
      }
      S("circle", { cx: 125, cy: 108, r: 70, fill: "none", stroke: "rgba(255,255,255,0.6)", "stroke-width": 1 }, g);
      // bank scale (fixed) and pointer (turns with the bank)
      let bank = "";
      for (const b of [-60, -45, -30, -20, -10, 0, 10, 20, 30, 45, 60]) {
        const r0 = 70, r1 = b % 30 === 0 ? 61 : 65, a = (b - 90) / D;
        bank += "M" + (125 + r0 * Math.cos(a)).toFixed(1) + "," + (108 + r0 * Math.sin(a)).toFixed(1) +
                "L" + (125 + r1 * Math.cos(a)).toFixed(1) + "," + (108 + r1 * Math.sin(a)).toFixed(1);
      }
      S("path", { d: bank, stroke: "#fff", "stroke-width": 1.2, fill: "none" }, g);
      this.bankPtr = S("path", { d: "M125,40 l-5,9 h10 z", fill: "#ffd23f" }, g);
      // aircraft symbol
      S("path", { d: "M85,108 h26 l8,8 l6,-8 l6,8 l8,-8 h26", fill: "none", stroke: "#ffd23f", "stroke-width": 3,
                  "stroke-linejoin": "round" }, g);
      S("circle", { cx: 125, cy: 108, r: 2.5, fill: "#ffd23f" }, g);
      // heading tape
      S("rect", { x: 55, y: 2, width: 140, height: 22, fill: "rgba(0,0,0,0.35)" }, g);
      this.tape = S("g", { "clip-path": "url(#tsv-hdg-clip)" }, g);
      this.tapeInner = S("g", {}, this.tape);
      // one path for every tick (fewer SVG elements to repaint), labels every 30 deg over -180..540
      let ticks = "";
      for (let h = -180; h <= 540; h += 10) ticks += "M" + (h * 1.6) + ",18V" + (h % 30 === 0 ? 11 : 15);
      S("path", { d: ticks, stroke: "#fff", "stroke-width": 1, fill: "none" }, this.tapeInner);
      for (let h = -180; h <= 540; h += 30) {
        const x = h * 1.6;
        {
          const hh = ((h % 360) + 360) % 360;
          const lab = { 0: "N", 90: "E", 180: "S", 270: "W" }[hh] || String(hh / 10).padStart(2, "0");
          S("text", { x: x, y: 10, fill: "#fff", "font-size": 9, "text-anchor": "middle", text: lab }, this.tapeInner);
        }
      }
      S("path", { d: "M125,24 l-4,6 h8 z", fill: "#ffd23f" }, g);
      const box = function (x, y, w, label, key, unitText, anchor) {
        S("rect", { x: x, y: y, width: w, height: 22, rx: 3, fill: "rgba(0,0,0,0.6)", stroke: "#fff", "stroke-width": 0.8 }, g);
        S("text", { x: x + w / 2, y: y - 4, fill: "#cfd8e3", "font-size": 8.5, "text-anchor": "middle", text: label }, g);
        const tx = S("text", { x: x + w / 2, y: y + 15, fill: "#fff", "font-size": 13, "font-weight": "bold",
                               "text-anchor": "middle", "data-hud": key, text: "" }, g);
        if (unitText) S("text", { x: x + w / 2, y: y + 33, fill: "#cfd8e3", "font-size": 8.5, "text-anchor": anchor || "middle", text: unitText }, g);
        return tx;
      };
      this.hdgBox = S("text", { x: 22, y: 16, fill: "#fff", "font-size": 11, "font-weight": "bold", "text-anchor": "middle",
                                "data-hud": "heading", text: "" }, g);
      S("text", { x: 22, y: 26, fill: "#cfd8e3", "font-size": 8, "text-anchor": "middle", text: "HDG deg" }, g);
      this.asText = box(4, 97, 46, "AIRSPEED", "airspeed", "m/s");
      this.htText = box(200, 97, 46, "HEIGHT", "height", "m AGL");
      this.refAs = S("text", { x: 27, y: 146, fill: "#ff8de0", "font-size": 9, "text-anchor": "middle", "data-hud": "ref_airspeed", text: "" }, g);
      this.vsText = S("text", { x: 223, y: 146, fill: "#fff", "font-size": 9, "text-anchor": "middle", "data-hud": "vs", text: "" }, g);
      this.refHt = S("text", { x: 223, y: 158, fill: "#ff8de0", "font-size": 9, "text-anchor": "middle", "data-hud": "ref_height", text: "" }, g);
      this.frameText = S("text", { x: 125, y: 194, fill: "#ffd23f", "font-size": 9, "text-anchor": "middle", "data-hud": "frame", text: "" }, g);
      this.row = S("text", { x: 125, y: 212, fill: "#fff", "font-size": 11, "text-anchor": "middle", text: "" }, g);
      this.rowParts = {};
      for (const k of ["elev", "alpha", "beta"]) {
        this.rowParts[k] = S("tspan", { "data-hud": k, text: "" }, this.row);
      }
    }

    buildSide() {
      const g = this.side;
      S("rect", { x: 0, y: 0, width: 150, height: 222, rx: 8, fill: "rgba(20,24,32,0.55)" }, g);
      S("text", { x: 75, y: 13, fill: "#cfd8e3", "font-size": 9, "text-anchor": "middle", text: "SIDE VIEW (from left wing)" }, g);
      S("line", { x1: 6, y1: 100, x2: 144, y2: 100, stroke: "rgba(255,255,255,0.45)", "stroke-width": 1, "stroke-dasharray": "4 3" }, g);
      S("text", { x: 140, y: 96, fill: "rgba(255,255,255,0.6)", "font-size": 8, "text-anchor": "end", text: "horizon" }, g);
      this.sideBody = S("g", {}, g);
      // airfoil profile, chord 64 px, nose at +x, CG at the origin (15 % chord behind the nose)
      S("path", { d: "M9.6,0 C8,-4 2,-5.5 -8,-5 C-26,-3.5 -44,-1 -54.4,0.4 C-44,1.2 -26,3 -8,3.6 C2,3.6 8,2.5 9.6,0 Z",
                  fill: "#e8e8e0", stroke: "#333", "stroke-width": 0.8 }, this.sideBody);
      S("circle", { cx: 9.6, cy: 0, r: 2, fill: "#ffa51e" }, this.sideBody);
      this.sideThrust = S("line", { stroke: "#ff7f0e", "stroke-width": 3, "marker-end": "url(#tsv-arrow-o)" }, this.sideBody);
      const defs = S("defs", {}, g);
      const mk = function (id, col) {
        const m = S("marker", { id: id, viewBox: "0 0 10 10", refX: 8, refY: 5, markerWidth: 4, markerHeight: 4, orient: "auto" }, defs);
        S("path", { d: "M0,0 L10,5 L0,10 z", fill: col }, m);
      };
      mk("tsv-arrow-o", "#ff7f0e"); mk("tsv-arrow-g", "#2ecc71"); mk("tsv-arrow-b", "#4aa3ff"); mk("tsv-arrow-w", "#bbbbbb");
      this.sideWeight = S("line", { x1: 75, y1: 100, x2: 75, y2: 140, stroke: "#bbbbbb", "stroke-width": 2, "marker-end": "url(#tsv-arrow-w)" }, g);
      this.sideVel = S("line", { x1: 75, y1: 100, x2: 75, y2: 100, stroke: "#2ecc71", "stroke-width": 2, "marker-end": "url(#tsv-arrow-g)" }, g);
      this.sideAir = S("line", { x1: 75, y1: 100, x2: 75, y2: 100, stroke: "#4aa3ff", "stroke-width": 2, "marker-end": "url(#tsv-arrow-b)" }, g);
      this.sideText = S("text", { x: 75, y: 184, fill: "#fff", "font-size": 10, "text-anchor": "middle", text: "" }, g);
      this.sideText2 = S("text", { x: 75, y: 198, fill: "#cfd8e3", "font-size": 9, "text-anchor": "middle", text: "" }, g);
      this.sideText3 = S("text", { x: 75, y: 212, fill: "#cfd8e3", "font-size": 9, "text-anchor": "middle", text: "" }, g);
    }

    update(t) {
      if (!this.visible || !T.data) return;
      const now = performance.now();
      const playing = T.last && T.last.playing;
      if (playing && now - (this.lastDraw || 0) < 95) return;  // 10 Hz while playing
      this.lastDraw = now;
      const run = T.data.runs[T.data.hud_run || 0] || T.data.runs[0];
      const st = T.flightState(run, t);
      const a = st.att;
      if (a) {
        setA(this.ball, "transform", "translate(125,108) rotate(" + (-a.roll).toFixed(2) + ") translate(0," + (a.pitch * this.ppd).toFixed(2) + ")");
        setA(this.bankPtr, "transform", "rotate(" + (-a.roll).toFixed(2) + ",125,108)");
        setA(this.tapeInner, "transform", "translate(" + (125 - a.heading * 1.6).toFixed(2) + ",0)");
        setT(this.hdgBox, T.fmt(Math.round(a.heading) % 360, 0).padStart(3, "0"));
        this.frameText.textContent = (a.hover ? "HOVER frame" : "WING frame") +
          "  pitch " + T.fmt(a.pitch, 1) + "\u00b0 roll " + T.fmt(a.roll, 1) + "\u00b0";
        setT(this.rowParts.elev, "\u03b8n " + T.fmt(a.elev, 1) + "\u00b0  ");
      }
      setT(this.asText, T.fmt(st.airspeed, 1));
      setT(this.htText, T.fmt(st.height, 1));
      setT(this.refAs, isFinite(st.refAirspeed) ? "ref " + T.fmt(st.refAirspeed, 1) : "");
      setT(this.refHt, isFinite(st.refHeight) ? "ref " + T.fmt(st.refHeight, 1) : "");
      setT(this.vsText, isFinite(st.vs) ? (st.vs >= 0 ? "\u2191" : "\u2193") + T.fmt(Math.abs(st.vs), 1) + " m/s" : "");
      setT(this.rowParts.alpha, "\u03b1 " + T.fmt(st.alpha, 1) + "\u00b0  ");
      setT(this.rowParts.beta, "\u03b2 " + T.fmt(st.beta, 1) + "\u00b0");
      if (a) this.updateSide(st);
      if (now - this.lastTable > 250 || !playing) { this.lastTable = now; this.updateTable(t); }
    }

    updateSide(st) {
      const a = st.att;
      // in-plane axes: h = heading direction (horizontal, NED), up
      const hr = a.heading / D, h = [Math.cos(hr), Math.sin(hr), 0];
      const proj = function (v) { return [v[0] * h[0] + v[1] * h[1], -v[2]]; };
      const nose = proj(a.b1);
      const ang = Math.atan2(nose[1], nose[0]) * D;
      setA(this.sideBody, "transform", "translate(75,100) rotate(" + (-ang).toFixed(2) + ")");
      const wgt = (T.data.mass || 0.438) * (T.data.g || 9.81);
      const tw = isFinite(st.thrust) ? st.thrust / wgt : NaN;
      const tl = isFinite(tw) ? Math.min(60, 40 * tw) : 0;
      setA(this.sideThrust, "x1", 9.6); setA(this.sideThrust, "y1", 0);
      setA(this.sideThrust, "x2", 9.6 + tl); setA(this.sideThrust, "y2", 0);
      this.sideThrust.style.display = tl > 2 ? "" : "none";
      const arrow = function (el, v) {
        const p = proj(v), sp = Math.hypot(p[0], p[1]);
        const L = Math.min(58, 3.5 * sp);
        if (!(sp > 0.2)) { if (el.style.display !== "none") el.style.display = "none"; return [NaN, sp]; }
        if (el.style.display) el.style.display = "";
        setA(el, "x2", (75 + L * p[0] / sp).toFixed(1)); setA(el, "y2", (100 - L * p[1] / sp).toFixed(1));
        return [Math.atan2(p[1], p[0]) * D, sp];
      };
      const g = arrow(this.sideVel, st.vel);
      const air = [st.vel[0] - st.wind[0], st.vel[1] - st.wind[1], st.vel[2] - st.wind[2]];
      arrow(this.sideAir, air);
      setT(this.sideText, "\u03b8n " + T.fmt(a.elev, 1) + "\u00b0   \u03b3 " + T.fmt(g[0], 1) + "\u00b0   \u03b1 " + T.fmt(st.alpha, 1) + "\u00b0");
      setT(this.sideText2, "T/W " + T.fmt(tw, 2) + "   speed " + T.fmt(g[1], 1) + " m/s");
      const tr = T.trimAt(st.airspeed);
      setT(this.sideText3, tr ? "trim here: \u03b8 " + T.fmt(tr.theta, 1) + "\u00b0 (\u0394 " + T.fmt(a.elev - tr.theta, 1) + ")" : "");
    }

    updateTable(t) {
      const d = T.data;
      const runs = d.runs;
      const sts = runs.map(function (r) { return T.flightState(r, t); });
      const rows = [
        ["phase", function (s) { return s.phase || "\u2013"; }],
        ["airspeed", function (s) { return T.fmt(s.airspeed, 2) + " m/s"; }],
        ["height", function (s) { return T.fmt(s.height, 2) + " m"; }],
        ["nose \u03b8n", function (s) { return s.att ? T.fmt(s.att.elev, 1) + "\u00b0" : "n/a"; }],
        ["\u03b1 / \u03b2", function (s) { return T.fmt(s.alpha, 1) + " / " + T.fmt(s.beta, 1) + "\u00b0"; }],
        ["heading", function (s) { return s.att ? T.fmt(s.att.heading, 1) + "\u00b0" : "n/a"; }],
        ["\u03c91 / \u03c92", function (s) { return T.fmt(s.omega1, 0) + " / " + T.fmt(s.omega2, 0) + " rpm"; }],
        ["\u03b41 / \u03b42", function (s) { return T.fmt(s.delta1, 1) + " / " + T.fmt(s.delta2, 1) + "\u00b0"; }],
        ["thrust", function (s) { return T.fmt(s.thrust, 2) + " N"; }],
        ["wind", function (s) { return s.wind.map(function (v) { return T.fmt(v, 1); }).join(" / ") + " m/s"; }],
      ];
      if (d.envelope) {
        rows.push(["trim at V", function (s) {
          const tr = T.trimAt(s.airspeed);
          return tr ? "\u03b8 " + T.fmt(tr.theta, 1) + "\u00b0 \u03c9 " + T.fmt(tr.omega, 0) + " \u03b4 " + T.fmt(tr.delta, 1) + "\u00b0" : "outside";
        }]);
        rows.push(["\u0394 from trim", function (s) {
          const tr = T.trimAt(s.airspeed);
          if (!tr || !s.att) return "\u2013";
          const om = 0.5 * (Math.abs(s.omega1) + Math.abs(s.omega2)), de = 0.5 * (s.delta1 + s.delta2);
          return "\u03b8 " + T.fmt(s.att.elev - tr.theta, 1) + " \u03c9 " + T.fmt(om - tr.omega, 0) + " \u03b4 " + T.fmt(de - tr.delta, 1);
        }]);
      }
      let html = "<table><tr><th>t = " + T.fmt(t, 2) + " s</th>";
      for (const r of runs) html += "<th style='color:" + r.color + "' title='" + r.name.replace(/'/g, "") + "'>" + escape(short(r.name)) + "</th>";
      html += "</tr>";
      for (const row of rows) {
        html += "<tr><td>" + row[0] + "</td>";
        for (const s of sts) html += "<td>" + escape(row[1](s)) + "</td>";
        html += "</tr>";
      }
      this.table.innerHTML = html + "</table>";
    }
  }
  function short(s) { return s.length > 16 ? s.slice(0, 15) + "\u2026" : s; }
  function escape(s) { return String(s).replace(/[&<>]/g, function (c) { return { "&": "&amp;", "<": "&lt;", ">": "&gt;" }[c]; }); }

  T.on("data", function () {
    if (!T.hud) T.hud = new Hud();
    T.hud.place();
    T.dirty = true;
  });
})(window.__tsv);
