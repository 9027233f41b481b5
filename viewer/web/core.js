/* Tail-sitter viewer overlay: core (data, clock, layout, commands, keyboard).
 *
 * Runs in viser's page: the live server's page or an exported offline HTML file.  It draws DOM
 * elements over viser's 3D canvas and reads these viser 1.1.1 client internals (the Python side
 * pins viser; tests/test_viewer_*.py fail if they change):
 *   window.__viserMutable.canvas / .camera / .scene / .requestRender()
 *   window.__viserMutable.nodePoseData[<clock node>].position = [t, trim point, flags]
 *   window.__viserMutable.sendMessage({type: "GuiUpdateMessage", uuid, updates: {value}})
 * The clock node is a scene frame the server moves to (t, trim, flags) with every frame, so the
 * overlay follows playback in the live page and in the recording of an exported file alike.
 * Commands (seek, play, step, speed) go back as value updates of a hidden GUI text field.
 */
(function (T) {
  "use strict";

  T.listeners = {};
  T.on = function (evt, fn) { (T.listeners[evt] = T.listeners[evt] || []).push(fn); };
  T.emit = function (evt, arg) {
    (T.listeners[evt] || []).forEach(function (fn) {
      try { fn(arg); } catch (e) { console.error("tsv " + evt + ":", e); }
    });
  };

  T.el = function (tag, attrs, parent) {
    const e = document.createElement(tag);
    if (attrs) {
      for (const k in attrs) {
        if (k === "text") e.textContent = attrs[k];
        else if (k === "style") e.style.cssText = attrs[k];
        else if (k.slice(0, 2) === "on") e.addEventListener(k.slice(2), attrs[k]);
        else e.setAttribute(k, attrs[k]);
      }
    }
    if (parent) parent.appendChild(e);
    return e;
  };
  T.svg = function (tag, attrs, parent) {
    const e = document.createElementNS("http://www.w3.org/2000/svg", tag);
    if (attrs) for (const k in attrs) {
      if (k === "text") e.textContent = attrs[k]; else e.setAttribute(k, attrs[k]);
    }
    if (parent) parent.appendChild(e);
    return e;
  };

  function bytes(b64) {
    const s = atob(b64);
    const out = new Uint8Array(s.length);
    for (let i = 0; i < s.length; i++) out[i] = s.charCodeAt(i);
    return out;
  }
  T.f64 = function (b64) { return new Float64Array(bytes(b64).buffer); };
  T.f32 = function (b64) { return new Float32Array(bytes(b64).buffer); };

  T.fmt = function (v, digits) {
    if (v === null || v === undefined || !isFinite(v)) return "n/a";
    const s = v.toFixed(digits);
    return s === "-0" || /^-0\.0*$/.test(s) ? s.slice(1) : s;
  };

  /* --- data ------------------------------------------------------------------------------- */

  function decodeRun(r) {
    const run = { name: r.name, color: r.color, light: r.light, index: r.index, t: T.f64(r.t), cols: {},
                  phases: r.phases || [], n: r.n };
    for (const k in r.cols) run.cols[k] = T.f32(r.cols[k]);
    run.t0 = run.t[0];
    run.t1 = run.t[run.t.length - 1];
    return run;
  }

  /* Index i with t[i] <= t < t[i+1] (clamped) and the fraction s. */
  T.bracket = function (run, t) {
    const ts = run.t, n = ts.length;
    if (n < 2 || t <= ts[0]) return [0, 0, 0];
    if (t >= ts[n - 1]) return [n - 1, n - 1, 0];
    let lo = 0, hi = n - 1;
    while (hi - lo > 1) { const mid = (lo + hi) >> 1; if (ts[mid] <= t) lo = mid; else hi = mid; }
    const dt = ts[hi] - ts[lo];
    return [lo, hi, dt > 0 ? (t - ts[lo]) / dt : 0];
  };
  /* Raw value of a column at t (linear interpolation, clamped); NaN if absent. */
  T.value = function (run, name, t, br) {
    const c = run.cols[name];
    if (!c) return NaN;
    const b = br || T.bracket(run, t);
    return c[b[0]] + b[2] * (c[b[1]] - c[b[0]]);
  };
  /* Display value (unit of the signal table) of a column at t. */
  T.display = function (run, name, t, br) {
    const s = T.data.signals[name];
    return T.value(run, name, t, br) * (s ? s.k : 1);
  };
  T.unit = function (name) { const s = T.data.signals[name]; return s && s.unit ? s.unit : ""; };
  T.phaseAt = function (run, t) {
    for (const p of run.phases) if (t >= p[0] && t <= p[1]) return p;
    return null;
  };

  T.load = function (p) {
    if (T.data && T.data.id === p.id) return;  // an exported file replays its messages on every loop
    const runs = p.runs.map(decodeRun);
    T.data = Object.assign({}, p, { runs: runs });
    T.localT = null;
    installStyle();
    ensureRoot();
    T.emit("data", T.data);
    T.last = null;
    if (!T.started) { T.started = true; requestAnimationFrame(frame); }
  };

  /* Live mode: rows appended to a run (same columns as the run). */
  T.append = function (a) {
    if (!T.data || T.data.id !== a.id) return;
    const run = T.data.runs[a.run];
    if (!run) return;
    const cat = function (x, y, Ctor) { const o = new Ctor(x.length + y.length); o.set(x); o.set(y, x.length); return o; };
    run.t = cat(run.t, T.f64(a.t), Float64Array);
    for (const k in a.cols) if (run.cols[k]) run.cols[k] = cat(run.cols[k], T.f32(a.cols[k]), Float32Array);
    run.phases = a.phases || run.phases;
    run.t1 = run.t[run.t.length - 1];
    run.n = run.t.length;
    T.data.t1 = Math.max(T.data.t1, run.t1);
    T.emit("append", run);
  };

  /* --- clock and commands ----------------------------------------------------------------- */

  T.clock = function () {
    const m = window.__viserMutable;
    const pd = m && m.nodePoseData && T.data ? m.nodePoseData[T.data.clock] : null;
    const pos = pd ? pd.position : null;
    const c = { t: pos ? pos[0] : (T.data ? T.data.t0 : 0), trim: pos ? Math.round(pos[1]) : -1,
                flags: pos ? Math.round(pos[2]) : 0 };
    if (T.localT !== null) {
      if (performance.now() - T.localSince > 400 && Math.abs(c.t - T.localT) < 1e-6) T.localT = null;
      else if (performance.now() - T.localSince > 1500) T.localT = null;
      else c.t = T.localT;
    }
    c.playing = (c.flags & 1) === 1;
    c.live = (c.flags & 2) === 2;
    return c;
  };

  T.canCommand = function () { return !!(T.data && T.data.bridge && window.__viserMutable); };
  let seq = 0;
  T.cmd = function (text) {
    if (!T.canCommand()) return false;
    seq += 1;
    window.__viserMutable.sendMessage({ type: "GuiUpdateMessage", uuid: T.data.bridge,
                                         updates: { value: seq + "|" + text } });
    return true;
  };
  /* An exported file has no server: seek through viser's own playback bar (its time field; the
     recording's time is the flight's time minus t0), which pauses the recording there. */
  function playbackInput() {
    return Array.prototype.find.call(document.querySelectorAll('input[inputmode="decimal"]'),
                                     function (e) { return !e.closest("#tsv-root"); }) || null;
  }
  let lastFileSeek = 0;
  function fileSeek(t, final) {
    const inp = playbackInput();
    const now = performance.now();
    if (!inp || (!final && now - lastFileSeek < 200)) return false;  // going back replays the recording
    lastFileSeek = now;
    const setter = Object.getOwnPropertyDescriptor(HTMLInputElement.prototype, "value").set;
    setter.call(inp, (t - T.data.t0).toFixed(3));
    inp.dispatchEvent(new Event("input", { bubbles: true }));
    return true;
  }
  /* Seek from a chart or the timeline: show the cursor there at once, tell the server. */
  let lastSeekSent = 0, pendingSeek = null;
  T.seek = function (t, final) {
    if (!T.data) return;
    t = Math.min(Math.max(t, T.data.t0), T.data.t1);
    T.localT = t;
    T.localSince = performance.now();
    if (!T.canCommand()) { fileSeek(t, final); return; }
    const now = performance.now();
    if (final || now - lastSeekSent > 50) { lastSeekSent = now; pendingSeek = null; T.cmd("seek " + t); }
    else pendingSeek = t;
  };
  /* The time of the sample n samples away from t in the primary run (keyboard stepping offline). */
  function sampleStep(t, n) {
    const ts = T.data.runs[0].t;
    let i = T.bracket(T.data.runs[0], t)[0];
    if (n < 0 && ts[i] < t - 1e-9) i += 1;
    return ts[Math.max(0, Math.min(ts.length - 1, i + n))];
  }

  /* --- layout: the overlay covers viser's 3D canvas ---------------------------------------- */

  function installStyle() {
    if (document.getElementById("tsv-style")) return;
    T.el("style", { id: "tsv-style", text: T.css || "" }, document.head);
  }

  function ensureRoot() {
    if (!T.root) {
      T.root = T.el("div", { id: "tsv-root", "class": "tsv-root" });
      T.layer = T.el("div", { "class": "tsv-layer" }, T.root);
    }
    if (!T.root.isConnected) document.body.appendChild(T.root);
  }

  /* The 3D area is the element viser gives its canvas (the part of the page left of the docked
     control panel, above an exported file's playback bar).  The plots dock takes the bottom of it:
     viser's canvas wrapper is shortened to what the dock leaves free (R3F resizes the drawing
     buffer), so the 3D view is rendered, resolved and composited for the free part only.  If
     that element cannot be found the dock lies over the canvas and sky.js frames the view above
     it (camera view offset) and scissors the hidden part away. */
  T.area = { left: 0, top: 0, width: 0, height: 0 };
  function wrapperOf(cv) {
    // canvas <- R3F's div <- R3F's container <- viser's wrapper (relative, 100 %) <- the 3D area
    const w = cv.parentElement && cv.parentElement.parentElement && cv.parentElement.parentElement.parentElement;
    return w && w.parentElement && w.style && w.style.position === "relative" ? w : null;
  }
  T.shrunk = false;
  function applyShrink(cv, area) {
    const w = wrapperOf(cv);
    const D = T.dock ? T.dock.occludedHeight() : 0;
    if (!w) { T.shrunk = false; return; }
    const h = D > 0 ? Math.max(40, Math.round(area.height - D)) + "px" : "100%";
    if (w.style.height !== h) { w.style.height = h; T.emit("resized", h); }
    T.shrunk = true;
  }
  function updateLayout() {
    ensureRoot();
    const m = window.__viserMutable;
    const cv = m && m.canvas;
    if (!cv || !cv.isConnected) return;
    const w = wrapperOf(cv);
    const r = (w ? w.parentElement : cv).getBoundingClientRect();
    const a = T.area;
    if (r.left !== a.left || r.top !== a.top || r.width !== a.width || r.height !== a.height) {
      T.area = { left: r.left, top: r.top, width: r.width, height: r.height };
      const s = T.root.style;
      s.left = r.left + "px"; s.top = r.top + "px"; s.width = r.width + "px"; s.height = r.height + "px";
      T.emit("layout", T.area);
    }
    applyShrink(cv, T.area);
  }
  T.updateLayout = updateLayout;
  /* Height (px) of the bottom of the 3D area the plots dock takes. */
  T.occluded = function () { return T.dock ? T.dock.occludedHeight() : 0; };
  /* Height (px) of the canvas hidden under the dock: 0 once the canvas is shortened. */
  T.canvasHidden = function () { return T.shrunk ? 0 : T.occluded(); };

  let lastLayoutCheck = 0, lastTimeEmit = 0;
  function frame(now) {
    requestAnimationFrame(frame);
    if (!T.data) return;
    if (now - lastLayoutCheck > 200) { lastLayoutCheck = now; updateLayout(); }
    if (pendingSeek !== null && now - lastSeekSent > 50) { const t = pendingSeek; pendingSeek = null; lastSeekSent = now; T.cmd("seek " + t); }
    const c = T.clock();
    const l = T.last;
    // while playing, the overlay follows at most every 45 ms (software rendering shares the CPU)
    const due = !c.playing || T.localT !== null || now - lastTimeEmit > 45;
    if (!l || T.dirty || c.trim !== l.trim || c.flags !== l.flags || (c.t !== l.t && due)) {
      T.dirty = false;
      T.last = c;
      lastTimeEmit = now;
      T.emit("time", c);
    }
    T.emit("frame", now);
  }
  window.addEventListener("resize", function () { lastLayoutCheck = 0; });

  /* --- keyboard shortcuts ------------------------------------------------------------------ */

  function isTyping(e) {
    const t = e.target;
    if (!t || !t.closest) return false;
    if (t.closest("input, textarea, select, [contenteditable=true], [role=slider], [role=combobox], [role=listbox]"))
      return true;
    return false;
  }
  T.keys = [
    ["Space", "play / pause"], ["\u2190 \u2192", "step one sample (Shift: 1 s)"], ["+ \u2212", "faster / slower"],
    ["Home End", "start / end"], ["C", "next camera"], ["H", "HUD on / off"], ["P", "plots on / off"],
  ];
  window.addEventListener("keydown", function (e) {
    if (!T.data || e.ctrlKey || e.metaKey || e.altKey || isTyping(e)) return;
    const live = T.canCommand();
    let cmd = null;
    switch (e.key) {
      case " ": cmd = "toggle"; break;
      case "ArrowRight": cmd = e.shiftKey ? "stepsec 1" : "step 1"; break;
      case "ArrowLeft": cmd = e.shiftKey ? "stepsec -1" : "step -1"; break;
      case "+": case "=": cmd = "speed 1"; break;
      case "-": case "_": cmd = "speed -1"; break;
      case "Home": cmd = "seek " + T.data.t0; break;
      case "End": cmd = "seek " + T.data.t1; break;
      case "c": case "C": cmd = "camera next"; break;
      case "h": case "H": if (T.hud) T.hud.toggle(); e.preventDefault(); return;
      case "p": case "P": if (T.dock) T.dock.toggle(); e.preventDefault(); return;
      default: return;
    }
    if (!live) {  // an exported file: Space is viser's playback bar's; seeking keys go through it
      const t = T.last ? T.last.t : T.data.t0;
      const to = cmd === "step 1" ? sampleStep(t, 1) : cmd === "step -1" ? sampleStep(t, -1)
        : cmd === "stepsec 1" ? t + 1 : cmd === "stepsec -1" ? t - 1
        : cmd.slice(0, 5) === "seek " ? parseFloat(cmd.slice(5)) : null;
      if (to === null) return;
      T.seek(to, true);
      e.preventDefault();
      e.stopPropagation();
      return;
    }
    T.cmd(cmd);
    // arrows would also turn viser's keyboard camera: this handler runs first (capture phase)
    e.preventDefault();
    e.stopPropagation();
  }, true);
})(window.__tsv);
