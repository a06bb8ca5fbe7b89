// regcloth viewer: plays one run, or two side by side, in plain WebGL 1 (no dependencies).
// The data (JSON, positions as base64 little-endian Float32 arrays, frame-major) is inlined
// in <script id="regcloth-data">. URL hash "#frame=N" shows frame N, paused; the same is
// available as window.regcloth.setFrame(N). window.regcloth.ready turns true after a draw.
(function () {
  "use strict";
  var data = JSON.parse(document.getElementById("regcloth-data").textContent);
  var canvas = document.getElementById("canvas");
  var errorBox = document.getElementById("error");
  var nFrames = data.frames.length;

  function decode(b64) {
    var s = atob(b64);
    var u8 = new Uint8Array(s.length);
    for (var i = 0; i < s.length; i++) u8[i] = s.charCodeAt(i);
    return new Float32Array(u8.buffer);
  }

  // ---- runs: positions, triangles, edges -------------------------------------------------
  var runs = data.runs.map(function (r) {
    var run = { label: r.label, topo: r.topology, n: r.particles, pos: decode(r.positions) };
    var tris = [], edges = [];
    if (r.topology.kind === "grid") {
      var w = r.topology.width, h = r.topology.height;
      for (var row = 0; row + 1 < h; row++)
        for (var c = 0; c + 1 < w; c++) {
          var a = row * w + c, b = a + 1, cc = a + w, d = cc + 1;
          tris.push(a, cc, d, a, d, b);
        }
      for (row = 0; row < h; row++)
        for (c = 0; c < w; c++) {
          var i = row * w + c;
          if (c + 1 < w) edges.push(i, i + 1);
          if (row + 1 < h) edges.push(i, i + w);
        }
    } else if (r.topology.kind === "line") {
      for (var k = 1; k < r.particles; k++) edges.push(k - 1, k);
    }
    run.tris = tris;
    run.edges = edges;
    return run;
  });

  function framePos(run, f) {
    return run.pos.subarray(f * run.n * 3, (f + 1) * run.n * 3);
  }

  // Bounds of every frame of every run: one camera for the whole animation.
  var lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
  runs.forEach(function (run) {
    for (var i = 0; i < run.pos.length; i += 3)
      for (var k = 0; k < 3; k++) {
        var v = run.pos[i + k];
        if (v < lo[k]) lo[k] = v;
        if (v > hi[k]) hi[k] = v;
      }
  });
  var center = [0, 1, 2].map(function (k) { return 0.5 * (lo[k] + hi[k]); });
  var radius = Math.max(1e-6, 0.5 * Math.hypot(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]));

  // ---- scalars for colouring ----------------------------------------------------------------
  var modes = [["none", "plain"]];
  if (runs.length === 2 && runs[0].n === runs[1].n) modes.push(["difference", "difference (m)"]);
  if (nFrames > 1) modes.push(["speed", data.timeKnown ? "speed (m/s)" : "speed (m/frame)"]);
  var sel = document.getElementById("colorMode");
  modes.forEach(function (m) {
    var o = document.createElement("option");
    o.value = m[0];
    o.textContent = m[1];
    sel.appendChild(o);
  });
  if (modes.length > 1 && modes[1][0] === "difference") sel.value = "difference";

  function scalars(mode, r, f) {
    var run = runs[r], n = run.n, out = new Float32Array(n), p = framePos(run, f);
    if (mode === "difference") {
      var q = framePos(runs[1 - r], f);
      for (var i = 0; i < n; i++)
        out[i] = Math.hypot(p[3 * i] - q[3 * i], p[3 * i + 1] - q[3 * i + 1], p[3 * i + 2] - q[3 * i + 2]);
    } else if (mode === "speed") {
      var g = f > 0 ? f - 1 : 0, pp = framePos(run, g);
      var dt = f > 0 ? (data.timeKnown ? data.times[f] - data.times[g] : f - g) : 1;
      for (i = 0; i < n; i++)
        out[i] = f > 0 ? Math.hypot(p[3 * i] - pp[3 * i], p[3 * i + 1] - pp[3 * i + 1], p[3 * i + 2] - pp[3 * i + 2]) / dt : 0;
    }
    return out;
  }
  var rangeCache = {};
  function scalarRange(mode) {
    if (rangeCache[mode]) return rangeCache[mode];
    var m = 0;
    for (var r = 0; r < runs.length; r++)
      for (var f = 0; f < nFrames; f++) {
        var s = scalars(mode, r, f);
        for (var i = 0; i < s.length; i++) if (s[i] > m) m = s[i];
      }
    rangeCache[mode] = [0, m > 0 ? m : 1];
    return rangeCache[mode];
  }
  var VIRIDIS = [[68, 1, 84], [71, 44, 122], [59, 81, 139], [44, 113, 142], [33, 144, 141],
    [39, 173, 129], [92, 200, 99], [170, 220, 50], [253, 231, 37]];
  function viridis(t, out, o) {
    t = Math.min(1, Math.max(0, t || 0)) * 8;
    var i = Math.min(7, Math.floor(t)), u = t - i, a = VIRIDIS[i], b = VIRIDIS[i + 1];
    for (var k = 0; k < 3; k++) out[o + k] = (a[k] + (b[k] - a[k]) * u) / 255;
  }

  // ---- WebGL -------------------------------------------------------------------------------
  var gl = canvas.getContext("webgl", { preserveDrawingBuffer: true, antialias: true });
  if (!gl) {
    errorBox.textContent = "WebGL is not available in this browser.";
    window.regcloth = { ready: false, error: "no webgl" };
    return;
  }
  var uintIndex = gl.getExtension("OES_element_index_uint");

  var VS = [
    "attribute vec3 aPos; attribute vec3 aNormal; attribute vec3 aColor;",
    "uniform mat4 uMvp; uniform float uPointSize;",
    "varying vec3 vNormal; varying vec3 vColor;",
    "void main() { gl_Position = uMvp * vec4(aPos, 1.0); vNormal = aNormal; vColor = aColor;",
    "  gl_PointSize = uPointSize; }"].join("\n");
  var FS = [
    "precision mediump float;",
    "varying vec3 vNormal; varying vec3 vColor;",
    "uniform vec3 uLight; uniform vec3 uView; uniform int uMode; uniform vec3 uFront; uniform vec3 uBack;",
    "uniform int uUseColor; uniform float uDim;",
    "void main() {",
    "  if (uMode == 2) { vec2 d = gl_PointCoord * 2.0 - 1.0; float r2 = dot(d, d); if (r2 > 1.0) discard;",
    "    float nz = sqrt(1.0 - r2); float l = 0.3 + 0.7 * max(0.0, 0.35 * -d.x + 0.6 * -d.y + 0.72 * nz);",
    "    gl_FragColor = vec4(vColor * l, 1.0); return; }",
    "  if (uMode == 1) { gl_FragColor = vec4(vColor * uDim, 1.0); return; }",
    "  vec3 n = normalize(vNormal); vec3 base = uFront;",
    "  if (!gl_FrontFacing) { n = -n; base = uBack; }",
    "  if (uUseColor == 1) base = gl_FrontFacing ? vColor : vColor * 0.85;",
    "  float diff = max(dot(n, uLight), 0.0);",
    "  float spec = 0.12 * pow(max(dot(n, normalize(uLight + uView)), 0.0), 24.0);",
    "  gl_FragColor = vec4(min(base * (0.3 + 0.7 * diff) + spec, 1.0), 1.0);",
    "}"].join("\n");
  function shader(type, src) {
    var s = gl.createShader(type);
    gl.shaderSource(s, src);
    gl.compileShader(s);
    if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error(gl.getShaderInfoLog(s));
    return s;
  }
  var prog = gl.createProgram();
  gl.attachShader(prog, shader(gl.VERTEX_SHADER, VS));
  gl.attachShader(prog, shader(gl.FRAGMENT_SHADER, FS));
  gl.linkProgram(prog);
  if (!gl.getProgramParameter(prog, gl.LINK_STATUS)) throw new Error(gl.getProgramInfoLog(prog));
  gl.useProgram(prog);
  var loc = {};
  ["aPos", "aNormal", "aColor"].forEach(function (a) { loc[a] = gl.getAttribLocation(prog, a); });
  ["uMvp", "uPointSize", "uLight", "uView", "uMode", "uFront", "uBack", "uUseColor", "uDim"].forEach(function (u) {
    loc[u] = gl.getUniformLocation(prog, u);
  });

  function indexBuffer(list) {
    var big = list.some(function (i) { return i > 65535; });
    if (big && !uintIndex) {
      errorBox.textContent = "This mesh needs 32-bit indices, which this WebGL lacks.";
    }
    var arr = big ? new Uint32Array(list) : new Uint16Array(list);
    var b = gl.createBuffer();
    gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, b);
    gl.bufferData(gl.ELEMENT_ARRAY_BUFFER, arr, gl.STATIC_DRAW);
    return { buf: b, count: arr.length, type: big ? gl.UNSIGNED_INT : gl.UNSIGNED_SHORT };
  }
  runs.forEach(function (run) {
    run.posBuf = gl.createBuffer();
    run.nrmBuf = gl.createBuffer();
    run.colBuf = gl.createBuffer();
    run.nrm = new Float32Array(run.n * 3);
    run.col = new Float32Array(run.n * 3);
    run.triIdx = run.tris.length ? indexBuffer(run.tris) : null;
    run.edgeIdx = run.edges.length ? indexBuffer(run.edges) : null;
  });

  // Area-weighted vertex normals of the grid at frame f.
  function normals(run, p) {
    var nr = run.nrm, t = run.tris;
    nr.fill(0);
    for (var k = 0; k < t.length; k += 3) {
      var a = 3 * t[k], b = 3 * t[k + 1], c = 3 * t[k + 2];
      var ux = p[b] - p[a], uy = p[b + 1] - p[a + 1], uz = p[b + 2] - p[a + 2];
      var vx = p[c] - p[a], vy = p[c + 1] - p[a + 1], vz = p[c + 2] - p[a + 2];
      var nx = uy * vz - uz * vy, ny = uz * vx - ux * vz, nz = ux * vy - uy * vx;
      [a, b, c].forEach(function (o) { nr[o] += nx; nr[o + 1] += ny; nr[o + 2] += nz; });
    }
    for (k = 0; k < nr.length; k += 3) {
      var l = Math.hypot(nr[k], nr[k + 1], nr[k + 2]) || 1;
      nr[k] /= l; nr[k + 1] /= l; nr[k + 2] /= l;
    }
    return nr;
  }

  // ---- camera ------------------------------------------------------------------------------
  var cam = { az: 30, el: 20, zoom: 1 };
  function resetCamera() { cam.az = 30; cam.el = 20; cam.zoom = 1; }
  function sub(a, b) { return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]; }
  function cross(a, b) { return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]; }
  function norm(a) { var l = Math.hypot(a[0], a[1], a[2]) || 1; return [a[0] / l, a[1] / l, a[2] / l]; }
  function dot(a, b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
  function camera(aspect) {
    var az = cam.az * Math.PI / 180, el = cam.el * Math.PI / 180, fov = 30 * Math.PI / 180;
    var dir = [Math.cos(el) * Math.sin(az), Math.sin(el), Math.cos(el) * Math.cos(az)];
    var fit = aspect < 1 ? 1 / aspect : 1;
    var dist = radius / Math.sin(fov / 2) * cam.zoom * Math.min(fit, 3) * 1.1;
    var eye = [center[0] + dir[0] * dist, center[1] + dir[1] * dist, center[2] + dir[2] * dist];
    var f = norm(sub(center, eye)), r = norm(cross(f, [0, 1, 0])), u = cross(r, f);
    var near = Math.max(dist - 2 * radius, dist * 0.01), far = dist + 2 * radius;
    var t = 1 / Math.tan(fov / 2);
    // Column-major projection * view.
    var view = [r[0], u[0], -f[0], 0, r[1], u[1], -f[1], 0, r[2], u[2], -f[2], 0,
      -dot(r, eye), -dot(u, eye), dot(f, eye), 1];
    var proj = [t / aspect, 0, 0, 0, 0, t, 0, 0, 0, 0, (far + near) / (near - far), -1,
      0, 0, 2 * far * near / (near - far), 0];
    var m = new Float32Array(16);
    for (var i = 0; i < 4; i++)
      for (var j = 0; j < 4; j++) {
        var s = 0;
        for (var k = 0; k < 4; k++) s += proj[k * 4 + j] * view[i * 4 + k];
        m[i * 4 + j] = s;
      }
    var light = norm([-0.35 * r[0] + 0.6 * u[0] - 0.72 * f[0], -0.35 * r[1] + 0.6 * u[1] - 0.72 * f[1],
      -0.35 * r[2] + 0.6 * u[2] - 0.72 * f[2]]);
    return { mvp: m, light: light, view: [-f[0], -f[1], -f[2]] };
  }

  // ---- drawing -----------------------------------------------------------------------------
  var state = { frame: 0, playing: false, clock: 0, last: null };
  var labels = document.getElementById("labels");
  runs.forEach(function (run) {
    var d = document.createElement("div");
    d.className = "label";
    d.textContent = run.label;
    labels.appendChild(d);
    run.labelEl = d;
  });
  function bindAttr(buf, a, arr) {
    gl.bindBuffer(gl.ARRAY_BUFFER, buf);
    gl.bufferData(gl.ARRAY_BUFFER, arr, gl.DYNAMIC_DRAW);
    gl.enableVertexAttribArray(a);
    gl.vertexAttribPointer(a, 3, gl.FLOAT, false, 0, 0);
  }
  function draw() {
    var dpr = window.devicePixelRatio || 1;
    var W = Math.max(1, Math.round(canvas.clientWidth * dpr)), H = Math.max(1, Math.round(canvas.clientHeight * dpr));
    if (canvas.width !== W || canvas.height !== H) { canvas.width = W; canvas.height = H; }
    gl.viewport(0, 0, W, H);
    gl.disable(gl.SCISSOR_TEST);
    gl.clearColor(0.93, 0.94, 0.96, 1);
    gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
    gl.enable(gl.DEPTH_TEST);
    var mode = sel.value, f = state.frame, useColor = mode !== "none";
    var rng = useColor ? scalarRange(mode) : [0, 1];
    var pw = Math.floor(W / runs.length);
    var c = camera(pw / H);
    runs.forEach(function (run, r) {
      gl.viewport(r * pw, 0, pw, H);
      gl.enable(gl.SCISSOR_TEST);
      gl.scissor(r * pw, 0, pw, H);
      var p = framePos(run, f);
      var s = useColor ? scalars(mode, r, f) : null;
      for (var i = 0; i < run.n; i++) {
        if (s) viridis((s[i] - rng[0]) / (rng[1] - rng[0]), run.col, 3 * i);
        else { run.col[3 * i] = 0.2; run.col[3 * i + 1] = 0.24; run.col[3 * i + 2] = 0.32; }
      }
      bindAttr(run.posBuf, loc.aPos, p);
      bindAttr(run.nrmBuf, loc.aNormal, run.tris.length ? normals(run, p) : run.nrm);
      bindAttr(run.colBuf, loc.aColor, run.col);
      gl.uniformMatrix4fv(loc.uMvp, false, c.mvp);
      gl.uniform3fv(loc.uLight, c.light);
      gl.uniform3fv(loc.uView, c.view);
      gl.uniform3f(loc.uFront, 74 / 255, 128 / 255, 196 / 255);
      gl.uniform3f(loc.uBack, 222 / 255, 148 / 255, 72 / 255);
      gl.uniform1i(loc.uUseColor, useColor ? 1 : 0);
      gl.uniform1f(loc.uPointSize, Math.max(3, Math.min(14, 0.02 * Math.min(pw, H))));
      if (run.triIdx) {
        gl.enable(gl.POLYGON_OFFSET_FILL);
        gl.polygonOffset(1, 1);
        gl.uniform1i(loc.uMode, 0);
        gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, run.triIdx.buf);
        gl.drawElements(gl.TRIANGLES, run.triIdx.count, run.triIdx.type, 0);
        gl.disable(gl.POLYGON_OFFSET_FILL);
        if (document.getElementById("wire").checked && run.edgeIdx) {
          gl.uniform1i(loc.uMode, 1);
          gl.uniform1f(loc.uDim, 0.0);
          if (!useColor) bindAttr(run.colBuf, loc.aColor, run.col.fill(0.16));
          gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, run.edgeIdx.buf);
          gl.uniform1f(loc.uDim, useColor ? 0.6 : 1.0);
          gl.drawElements(gl.LINES, run.edgeIdx.count, run.edgeIdx.type, 0);
        }
      } else {
        if (run.edgeIdx) {
          gl.uniform1i(loc.uMode, 1);
          gl.uniform1f(loc.uDim, 1.0);
          gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, run.edgeIdx.buf);
          gl.drawElements(gl.LINES, run.edgeIdx.count, run.edgeIdx.type, 0);
        }
        gl.uniform1i(loc.uMode, 2);
        gl.drawArrays(gl.POINTS, 0, run.n);
      }
      run.labelEl.style.left = ((r + 0.5) * pw / dpr) + "px";
    });
    var legend = document.getElementById("legend");
    legend.style.display = useColor ? "block" : "none";
    if (useColor) {
      document.getElementById("legendTitle").textContent = sel.options[sel.selectedIndex].textContent;
      document.getElementById("legendMin").textContent = rng[0].toPrecision(3);
      document.getElementById("legendMax").textContent = rng[1].toPrecision(3);
    }
    var label = document.getElementById("frameLabel");
    label.textContent = "frame " + (f + 1) + "/" + nFrames +
      (data.timeKnown ? "  t = " + data.times[f].toFixed(3) + " s" : "");
    document.body.setAttribute("data-frame", String(f));
    window.regcloth.ready = true;
  }

  // ---- controls ----------------------------------------------------------------------------
  var scrubber = document.getElementById("scrubber");
  var playBtn = document.getElementById("play");
  scrubber.max = String(nFrames - 1);
  function setFrame(n) {
    n = Math.max(0, Math.min(nFrames - 1, Math.round(Number(n) || 0)));
    state.frame = n;
    scrubber.value = String(n);
    state.clock = data.times[n];
    draw();
  }
  function setPlaying(p) {
    state.playing = p && nFrames > 1;
    state.last = null;
    playBtn.textContent = state.playing ? "Pause" : "Play";
    if (state.playing) requestAnimationFrame(tick);
  }
  function tick(now) {
    if (!state.playing) return;
    if (state.last !== null) {
      var rate = Number(document.getElementById("rate").value);
      state.clock += (now - state.last) / 1000 * rate * (data.timeKnown ? 1 : data.fps);
      var end = data.times[nFrames - 1];
      if (state.clock > end) state.clock = data.times[0];
      var f = state.frame;
      while (f + 1 < nFrames && data.times[f + 1] <= state.clock) f++;
      while (f > 0 && data.times[f] > state.clock) f--;
      if (f !== state.frame) { state.frame = f; scrubber.value = String(f); draw(); }
    }
    state.last = now;
    requestAnimationFrame(tick);
  }
  scrubber.addEventListener("input", function () { setPlaying(false); setFrame(scrubber.value); });
  playBtn.addEventListener("click", function () { setPlaying(!state.playing); });
  sel.addEventListener("change", draw);
  document.getElementById("wire").addEventListener("change", draw);
  window.addEventListener("resize", draw);
  window.addEventListener("keydown", function (e) {
    if (e.target && e.target.tagName === "SELECT") return;
    if (e.key === " ") { setPlaying(!state.playing); e.preventDefault(); }
    if (e.key === "ArrowRight") { setPlaying(false); setFrame(state.frame + 1); }
    if (e.key === "ArrowLeft") { setPlaying(false); setFrame(state.frame - 1); }
  });
  var drag = null;
  canvas.addEventListener("mousedown", function (e) { drag = [e.clientX, e.clientY]; canvas.style.cursor = "grabbing"; });
  window.addEventListener("mouseup", function () { drag = null; canvas.style.cursor = "grab"; });
  window.addEventListener("mousemove", function (e) {
    if (!drag) return;
    cam.az -= (e.clientX - drag[0]) * 0.4;
    cam.el = Math.max(-89, Math.min(89, cam.el + (e.clientY - drag[1]) * 0.4));
    drag = [e.clientX, e.clientY];
    draw();
  });
  canvas.addEventListener("wheel", function (e) {
    cam.zoom = Math.max(0.05, Math.min(20, cam.zoom * Math.exp(e.deltaY * 0.001)));
    e.preventDefault();
    draw();
  }, { passive: false });
  canvas.addEventListener("dblclick", function () { resetCamera(); draw(); });

  function fromHash() {
    var m = /(?:^#|&)frame=(-?\d+)/.exec(window.location.hash);
    if (m) { setPlaying(false); setFrame(parseInt(m[1], 10)); return true; }
    return false;
  }
  window.addEventListener("hashchange", fromHash);
  window.regcloth = { ready: false, frameCount: nFrames, setFrame: function (n) { setPlaying(false); setFrame(n); },
    play: function () { setPlaying(true); }, pause: function () { setPlaying(false); } };
  if (!fromHash()) { setFrame(0); setPlaying(true); }
})();
