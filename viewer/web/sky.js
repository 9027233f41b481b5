/* Tail-sitter viewer overlay: sky, ground and horizon; framing of the 3D view above the dock.
 *
 * viser's WebGL canvas is transparent, so the sky and the ground are a CSS gradient on the canvas
 * element itself, split exactly at the horizon: the horizon of a flat ground is the vanishing line
 * of horizontal directions, whatever the camera height, so everything below it on the screen is
 * ground (above it when the camera is under the ground).  Recomputed in the scene's
 * onBeforeRender hook from the very camera three.js is about to use: it never lags the 3D
 * picture, and it costs no WebGL pixel (a full-screen sky pass would halve the frame rate of a
 * software renderer).
 *
 * The canvas normally ends above the plots dock (core.js); where it cannot be shortened the dock
 * lies over it and the same hook shifts the camera's principal point up by half the height the
 * dock hides (camera.setViewOffset, scale unchanged) and scissors that part away: either way the
 * look-at point -- the followed vehicle -- sits at the centre of the free part of the 3D view.
 */
(function (T) {
  "use strict";

  T.options = T.options || { sky: true };
  const COLORS = { skyTop: "#4a86cf", skyLow: "#cfe3f5", groundFar: "#a9a98e", groundNear: "#6f6c52" };

  function project(cam, d) {
    // a direction at infinity: clip = P * V * (d, 0)
    const e = cam.matrixWorldInverse.elements, p = cam.projectionMatrix.elements;
    const vx = e[0] * d[0] + e[4] * d[1] + e[8] * d[2];
    const vy = e[1] * d[0] + e[5] * d[1] + e[9] * d[2];
    const vz = e[2] * d[0] + e[6] * d[1] + e[10] * d[2];
    const cx = p[0] * vx + p[4] * vy + p[8] * vz;
    const cy = p[1] * vx + p[5] * vy + p[9] * vz;
    const cw = p[3] * vx + p[7] * vy + p[11] * vz;
    return [cx, cy, cw];
  }

  /* viser's world (z up) -> three.js world: the rotation of viser's root node "" */
  function rootQuat() {
    const st = window.__viserSceneTree ? window.__viserSceneTree.getState() : null;
    const q = st && st[""] && st[""].wxyz;
    return q || [1, 0, 0, 0];
  }
  function rot(q, v) {  // rotate v by the unit quaternion q = [w, x, y, z]
    const w = q[0], x = q[1], y = q[2], z = q[3];
    const tx = 2 * (y * v[2] - z * v[1]), ty = 2 * (z * v[0] - x * v[2]), tz = 2 * (x * v[1] - y * v[0]);
    return [v[0] + w * tx + (y * tz - z * ty), v[1] + w * ty + (z * tx - x * tz), v[2] + w * tz + (x * ty - y * tx)];
  }

  /* Screen y (px from the top) of the horizon when it is level on the screen, and whether the camera
     is under the ground; null when the camera looks straight up or down. */
  function horizon(cam, W, H) {
    cam.updateMatrixWorld();
    const q = rootQuat(), qi = [q[0], -q[1], -q[2], -q[3]];
    const m = cam.matrixWorld.elements;
    const f = rot(qi, [-m[8], -m[9], -m[10]]);
    const n = Math.hypot(f[0], f[1]);
    const camWorld = rot(qi, [m[12], m[13], m[14]]);
    const below = camWorld[2] < (T.data.ground_z_scene || 0);
    if (n < 1e-3) return { flat: true, y: f[2] < 0 ? (below ? 1e5 : -1e5) : (below ? -1e5 : 1e5), below: below };
    const fh = [f[0] / n, f[1] / n], r = [fh[1], -fh[0]];
    const ys = [];
    for (const s of [-1, 1]) {
      const c = project(cam, rot(q, [fh[0] + s * r[0], fh[1] + s * r[1], 0]));
      if (!(c[2] > 1e-9)) return null;
      ys.push((1 - c[1] / c[2]) / 2 * H);
    }
    return { flat: Math.abs(ys[0] - ys[1]) < 0.5, y: Math.round(0.5 * (ys[0] + ys[1])), below: below };
  }

  let lastCss = "";
  function sky(cam, W, H) {
    const cv = window.__viserMutable.canvas;
    if (!T.options.sky) { if (lastCss !== "none") { cv.style.background = ""; lastCss = "none"; } return; }
    cam.updateMatrixWorld();
    const q = rootQuat(), qi = [q[0], -q[1], -q[2], -q[3]];
    const m = cam.matrixWorld.elements;
    const f = rot(qi, [-m[8], -m[9], -m[10]]);  // camera forward, viser world (z up)
    let fh = [f[0], f[1]];
    let n = Math.hypot(fh[0], fh[1]);
    if (n < 1e-6) { const u = rot(qi, [m[4], m[5], m[6]]); fh = [u[0], u[1]]; n = Math.hypot(fh[0], fh[1]) || 1; }
    fh = [fh[0] / n, fh[1] / n];
    const r = [fh[1], -fh[0]];
    const P = function (d) { return project(cam, rot(q, d)); };
    const pts = [];
    for (const s of [-1, 1]) {
      const c = P([fh[0] + s * 2 * r[0], fh[1] + s * 2 * r[1], 0]);
      if (c[2] > 1e-9) pts.push([(c[0] / c[2] + 1) / 2 * W, (1 - c[1] / c[2]) / 2 * H]);
    }
    const camWorld = rot(qi, [m[12], m[13], m[14]]);
    const camZ = camWorld[2], groundZ = T.data.ground_z_scene || 0;
    const below = camZ < groundZ;
    let css;
    if (pts.length < 2) {
      const down = f[2] < 0;
      css = (down !== below) ? COLORS.groundNear : COLORS.skyTop;
    } else {
      let gx = -(pts[1][1] - pts[0][1]), gy = pts[1][0] - pts[0][0];
      const gl = Math.hypot(gx, gy) || 1;
      gx /= gl; gy /= gl;
      // orient g from the sky side to the ground side: the screen projection of "up" points to the sky
      const up = P([fh[0], fh[1], 0.5]);
      if (up[2] > 1e-9) {
        const ux = (up[0] / up[2] + 1) / 2 * W - pts[0][0], uy = (1 - up[1] / up[2]) / 2 * H - pts[0][1];
        if (ux * gx + uy * gy > 0) { gx = -gx; gy = -gy; }
      }
      // quantised (0.1 deg, 1 px) so that a still horizon never re-rasterises the background
      let deg = Math.round(Math.atan2(gx, -gy) * 1800 / Math.PI) / 10;
      if (deg < 0) deg += 360;
      if (deg >= 360) deg -= 360;
      const ang = deg * Math.PI / 180;
      const L = Math.abs(W * Math.sin(ang)) + Math.abs(H * Math.cos(ang));
      const p = Math.round((pts[0][0] - W / 2) * Math.sin(ang) - (pts[0][1] - H / 2) * Math.cos(ang) + L / 2);
      const a = below ? [COLORS.groundNear, COLORS.groundFar] : [COLORS.skyTop, COLORS.skyLow];
      const b = below ? [COLORS.skyLow, COLORS.skyTop] : [COLORS.groundFar, COLORS.groundNear];
      css = "linear-gradient(" + deg.toFixed(1) + "deg, " + a[0] + " " + (p - Math.max(H, 200)) + "px, " +
            a[1] + " " + p + "px, " + b[0] + " " + p + "px, " + b[1] + " " + Math.round(p + Math.max(H * 0.8, 150)) + "px)";
    }
    if (css !== lastCss) { cv.style.background = css; lastCss = css; T.skyChanges = (T.skyChanges || 0) + 1; }
  }

  function frameView(renderer, cam, W, H) {
    const D = Math.min(T.canvasHidden(), H - 40);
    if (D <= 0) {
      if (cam.view && cam.view.enabled) cam.clearViewOffset();
      if (renderer.getScissorTest()) renderer.setScissorTest(false);
      return 0;
    }
    const oy = D / 2;
    const v = cam.view;
    if (!v || !v.enabled || v.fullWidth !== W || v.fullHeight !== H || v.offsetY !== oy || v.width !== W || v.height !== H)
      cam.setViewOffset(W, H, 0, oy, W, H);
    // draw nothing under the dock: it hides that part of the canvas (a third of the pixels)
    renderer.setScissor(0, D, W, H - D);
    renderer.setScissorTest(true);
    return D;
  }

  /* Sky and ground as scissored clears of the colour buffer (opaque, no full-screen pass): bands
     of colour above and below the horizon line, which is horizontal for viser's cameras (no roll). */
  const BANDS = 14;
  const mix = function (a, b, f) {
    const pa = parseInt(a.slice(1), 16), pb = parseInt(b.slice(1), 16);
    const c = [16, 8, 0].map(function (sh) { const x = (pa >> sh) & 255, y = (pb >> sh) & 255; return Math.round(x + (y - x) * f); });
    return (c[0] << 16) | (c[1] << 8) | c[2];
  };
  function clearSky(renderer, W, H, D, yh, below) {
    const top = H - D;  // height of the free region, from the canvas top
    const band = function (y0, y1, color) {  // y from the canvas top
      const a = Math.max(0, Math.min(top, y0)), b = Math.max(0, Math.min(top, y1));
      if (b <= a) return;
      renderer.setScissor(0, H - b, W, b - a);
      renderer.setClearColor(color, 1);
      renderer.clear(true, false, false);
    };
    const sky = below ? [COLORS.groundNear, COLORS.groundFar] : [COLORS.skyTop, COLORS.skyLow];
    const gnd = below ? [COLORS.skyLow, COLORS.skyTop] : [COLORS.groundFar, COLORS.groundNear];
    const hs = Math.max(H, 200), hg = Math.max(H * 0.8, 150);
    for (let i = 0; i < BANDS; i++) band(yh - hs + hs * i / BANDS, yh - hs + hs * (i + 1) / BANDS, mix(sky[0], sky[1], (i + 0.5) / BANDS));
    band(-1e5, yh - hs, mix(sky[0], sky[0], 0));
    for (let i = 0; i < BANDS; i++) band(yh + hg * i / BANDS, yh + hg * (i + 1) / BANDS, mix(gnd[0], gnd[1], (i + 0.5) / BANDS));
    band(yh + hg, 1e5, mix(gnd[1], gnd[1], 0));
    renderer.setScissor(0, D, W, H - D);
    renderer.clear(false, true, true);
  }

  function beforeRender(renderer, cam) {
    if (!T.data) return;
    const cv = window.__viserMutable.canvas;
    const W = cv.clientWidth, H = cv.clientHeight;
    if (!W || !H) return;
    const D = frameView(renderer, cam, W, H);
    const mode = T.options.sky === true ? (T.options.skyMode || "clear") : "off";
    if (mode === "clear") {
      const hz = horizon(cam, W, H);
      if (hz && hz.flat) {
        if (lastCss !== "none") { cv.style.background = ""; lastCss = "none"; }
        if (renderer.autoClear) renderer.autoClear = false;
        if (!renderer.getScissorTest()) { renderer.setScissor(0, 0, W, H); renderer.setScissorTest(true); }
        clearSky(renderer, W, H, D, hz.y, hz.below);
        return;
      }
    }
    if (!renderer.autoClear) { renderer.autoClear = true; renderer.setClearColor(0x000000, 0); }
    sky(cam, W, H);
  }

  function hook() {
    const m = window.__viserMutable;
    if (!m || !m.scene || !m.canvas) return;
    if (m.scene.__tsvHook) return;
    const prev = m.scene.onBeforeRender;
    m.scene.onBeforeRender = function (renderer, scene, camera) {
      try { beforeRender(renderer, camera); } catch (e) { console.error("tsv sky:", e); }
      if (prev) prev.apply(this, arguments);
    };
    m.scene.__tsvHook = true;
    m.requestRender();
  }
  T.on("frame", hook);
  T.on("occluded", function () { const m = window.__viserMutable; if (m) m.requestRender(); });
  T.setOption = function (k, v) {
    T.options[k] = v;
    if (k === "hud" && T.hud && T.hud.visible !== v) T.hud.toggle();
    if (k === "plots" && T.dock) T.dock.setMode(v ? "normal" : "hidden");
    const m = window.__viserMutable;
    if (m) m.requestRender();
  };
})(window.__tsv);
