// The report's 3-D view of the runner: one panel a method, points coloured by their time within
// the frame, drawn with a perspective projection on a 2-D canvas (no WebGL, no libraries, so it
// opens from the output folder in any browser). Data: window.SPRINTBLUR_VIEW3D_DATA, written by
// sprintblur.report_viewer. State for tests: window.sprintblurViewer. URL fragment "#selftest"
// moves the controls and writes what was drawn into <pre id="view3d-selftest">; "#frame=N"
// opens at frame N.
(function () {
  "use strict";
  var root = document.getElementById("view3d");
  var DATA = window.SPRINTBLUR_VIEW3D_DATA;
  if (!root) return;
  if (!DATA) {
    root.textContent = "The 3-D view's data (view3d_data.js) is missing beside this page.";
    return;
  }

  var BACKGROUND = [20, 22, 26];
  var PANEL_HEIGHT = 440;
  var CAMERA_DISTANCE = 7.0;      // metres from the runner: a mild perspective
  var METRES_IN_VIEW = 2.4;       // vertical extent shown at zoom 1
  var PRESETS = {side: [0, 0.12], rear: [-Math.PI / 2, 0.12], front: [Math.PI / 2, 0.12], top: [0, Math.PI / 2 - 1e-3]};

  function decode(b64, Type) {
    var bin = atob(b64), bytes = new Uint8Array(bin.length);
    for (var i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
    return new Type(bytes.buffer);
  }

  // ---- the data ----------------------------------------------------------------------------
  var frames = DATA.frames, nFrames = frames.length;
  var timeSets = DATA.time_sets.map(function (b) { return decode(b, Uint8Array); });
  var methods = DATA.methods.map(function (m) {
    var offsets = [0];
    for (var k = 0; k < m.counts.length; k++) offsets.push(offsets[k] + m.counts[k]);
    return {name: m.name, title: m.title, counts: m.counts, offsets: offsets,
            xyz: decode(m.xyz, Int16Array), times: timeSets[m.times]};
  });
  var centre = DATA.centre, step = DATA.step;

  // A viridis-like ramp: early points dark blue, late ones yellow.
  var STOPS = [[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]];
  var palette = [];
  for (var c = 0; c < 256; c++) {
    var u = c / 255 * (STOPS.length - 1), i0 = Math.min(Math.floor(u), STOPS.length - 2), w = u - i0;
    var rgb = [0, 1, 2].map(function (j) { return Math.round(STOPS[i0][j] * (1 - w) + STOPS[i0 + 1][j] * w); });
    palette.push("rgb(" + rgb.join(",") + ")");
  }

  // ---- the state ---------------------------------------------------------------------------
  var view = {frame: 0, yaw: PRESETS.side[0], pitch: PRESETS.side[1], zoom: 1, follow: true, grid: true,
              pointSize: 2, speed: 1, target: [centre[0], centre[1], centre[2]]};
  var shown = {};
  (DATA.shown || []).forEach(function (n) { shown[n] = true; });
  if (!methods.some(function (m) { return shown[m.name]; }) && methods.length) shown[methods[0].name] = true;
  var panels = [];
  var lastDraw = {count: 0, checksum: 0};
  var timer = null;

  // ---- the page ----------------------------------------------------------------------------
  function el(tag, attrs, text) {
    var e = document.createElement(tag);
    for (var k in attrs || {}) e.setAttribute(k, attrs[k]);
    if (text !== undefined) e.textContent = text;
    return e;
  }
  var style = el("style", {}, "#view3d{font:13px sans-serif;color:#222}" +
    "#view3d .v3-row{display:flex;flex-wrap:wrap;gap:6px 14px;align-items:center;margin:4px 0}" +
    "#view3d .v3-panels{display:flex;gap:4px}#view3d .v3-panel{flex:1;min-width:0;position:relative}" +
    "#view3d canvas{display:block;width:100%;background:rgb(" + BACKGROUND.join(",") + ");cursor:grab;touch-action:none}" +
    "#view3d .v3-title{position:absolute;left:6px;top:4px;color:#eee;font-size:12px;pointer-events:none}" +
    "#view3d input[type=range]{flex:1;min-width:200px}#view3d .v3-legend{height:10px;width:160px;display:inline-block;" +
    "background:linear-gradient(90deg," + [0, 64, 128, 191, 255].map(function (i) { return palette[i]; }).join(",") + ")}");
  document.head.appendChild(style);

  var methodRow = el("div", {"class": "v3-row"});
  methodRow.appendChild(el("span", {}, "methods:"));
  methods.forEach(function (m) {
    var label = el("label"), box = el("input", {type: "checkbox", "data-method": m.name});
    box.checked = !!shown[m.name];
    box.addEventListener("change", function () { shown[m.name] = box.checked; layout(); });
    label.appendChild(box);
    label.appendChild(document.createTextNode(" " + m.title));
    methodRow.appendChild(label);
  });
  var controls = el("div", {"class": "v3-row"});
  var playButton = el("button", {type: "button", id: "view3d-play"}, "play");
  var slider = el("input", {type: "range", id: "view3d-frame", min: "0", max: String(Math.max(nFrames - 1, 0)),
                            step: "1", value: "0"});
  var frameLabel = el("span", {id: "view3d-frame-label"});
  var speed = el("select", {id: "view3d-speed"});
  [["0.25", "1/4 speed"], ["0.5", "1/2 speed"], ["1", "real time"]].forEach(function (o) {
    var opt = el("option", {value: o[0]}, o[1]);
    if (o[0] === "1") opt.selected = true;
    speed.appendChild(opt);
  });
  controls.appendChild(playButton);
  controls.appendChild(slider);
  controls.appendChild(frameLabel);
  controls.appendChild(speed);
  var viewRow = el("div", {"class": "v3-row"});
  viewRow.appendChild(el("span", {}, "view:"));
  Object.keys(PRESETS).forEach(function (name) {
    var b = el("button", {type: "button", "data-view": name}, name);
    b.addEventListener("click", function () { view.yaw = PRESETS[name][0]; view.pitch = PRESETS[name][1]; draw(); });
    viewRow.appendChild(b);
  });
  var followLabel = el("label"), followBox = el("input", {type: "checkbox"});
  followBox.checked = true;
  followBox.addEventListener("change", function () { view.follow = followBox.checked; draw(); });
  followLabel.appendChild(followBox);
  followLabel.appendChild(document.createTextNode(" follow the runner"));
  viewRow.appendChild(followLabel);
  var legend = el("span");
  legend.appendChild(document.createTextNode("time in the frame: 0 "));
  legend.appendChild(el("span", {"class": "v3-legend"}));
  legend.appendChild(document.createTextNode(" " + Math.round(DATA.frame_duration * 1000) + " ms"));
  viewRow.appendChild(legend);
  var panelRow = el("div", {"class": "v3-panels"});
  root.appendChild(methodRow);
  root.appendChild(panelRow);
  root.appendChild(controls);
  root.appendChild(viewRow);

  // ---- drawing -----------------------------------------------------------------------------
  function layout() {
    panelRow.textContent = "";
    panels = [];
    methods.forEach(function (m) {
      if (!shown[m.name]) return;
      var div = el("div", {"class": "v3-panel"}), canvas = el("canvas", {"data-method": m.name});
      div.appendChild(canvas);
      div.appendChild(el("div", {"class": "v3-title"}, m.title));
      panelRow.appendChild(div);
      attachMouse(canvas);
      panels.push({method: m, canvas: canvas, label: div.lastChild});
    });
    if (!panels.length) panelRow.appendChild(el("p", {}, "Tick a method to show it."));
    var ratio = window.devicePixelRatio || 1;
    panels.forEach(function (p) {
      var width = Math.max(p.canvas.getBoundingClientRect().width || panelRow.clientWidth / panels.length, 120);
      p.canvas.width = Math.round(width * ratio);
      p.canvas.height = Math.round(PANEL_HEIGHT * ratio);
      p.canvas.style.height = PANEL_HEIGHT + "px";
    });
    draw();
  }

  function context(canvas) {
    // A few thousand squares a frame draw as fast in memory, and the pixels stay readable.
    return canvas.getContext("2d", {willReadFrequently: true});
  }

  function camera(canvas) {
    var cy = Math.cos(view.yaw), sy = Math.sin(view.yaw), cp = Math.cos(view.pitch), sp = Math.sin(view.pitch);
    var scale = view.zoom * canvas.height / METRES_IN_VIEW;
    var t = view.target, w = canvas.width / 2, h = canvas.height / 2;
    // world (x ahead, y left, z up) -> screen: yaw turns about z, pitch tilts about the screen's x
    return function (x, y, z, out) {
      var px = x - t[0], py = y - t[1], pz = z - t[2];
      var right = cy * px + sy * py, ahead = -sy * px + cy * py;
      var up = cp * pz + sp * ahead, depth = cp * ahead - sp * pz;
      var f = scale * CAMERA_DISTANCE / Math.max(CAMERA_DISTANCE + depth, 0.05);
      out[0] = w + right * f;
      out[1] = h - up * f;
      out[2] = depth;
    };
  }

  function drawGrid(ctx, project) {
    // The track (z = 0) as a 1 m grid around the runner, for orientation while turning.
    var a = [0, 0, 0], b = [0, 0, 0], x0 = Math.round(view.target[0]), y0 = Math.round(view.target[1]);
    ctx.strokeStyle = "rgba(160,160,160,0.35)";
    ctx.lineWidth = 1;
    ctx.beginPath();
    for (var i = -4; i <= 4; i++) {
      project(x0 + i, y0 - 4, 0, a); project(x0 + i, y0 + 4, 0, b);
      ctx.moveTo(a[0], a[1]); ctx.lineTo(b[0], b[1]);
      project(x0 - 4, y0 + i, 0, a); project(x0 + 4, y0 + i, 0, b);
      ctx.moveTo(a[0], a[1]); ctx.lineTo(b[0], b[1]);
    }
    ctx.stroke();
  }

  function draw() {
    var k = view.frame;
    if (view.follow && DATA.follow[k]) view.target = DATA.follow[k].slice();
    var count = 0, hash = 2166136261, s = [0, 0, 0];
    var ratio = window.devicePixelRatio || 1, size = Math.max(1, Math.round(view.pointSize * ratio));
    panels.forEach(function (p) {
      var ctx = context(p.canvas), project = camera(p.canvas), m = p.method;
      ctx.fillStyle = "rgb(" + BACKGROUND.join(",") + ")";
      ctx.fillRect(0, 0, p.canvas.width, p.canvas.height);
      if (view.grid) drawGrid(ctx, project);
      var n = m.counts[k] || 0, first = m.offsets[k], sx = new Float32Array(n), sy = new Float32Array(n),
          depth = new Float32Array(n), order = new Array(n);
      for (var i = 0; i < n; i++) {
        var j = 3 * (first + i);
        project(centre[0] + m.xyz[j] * step, centre[1] + m.xyz[j + 1] * step, centre[2] + m.xyz[j + 2] * step, s);
        sx[i] = s[0]; sy[i] = s[1]; depth[i] = s[2]; order[i] = i;
      }
      order.sort(function (a, b) { return depth[b] - depth[a]; });   // far points first
      for (var o = 0; o < n; o++) {
        var q = order[o], colour = m.times[first + q], px = Math.round(sx[q]), py = Math.round(sy[q]);
        ctx.fillStyle = palette[colour];
        ctx.fillRect(px - (size >> 1), py - (size >> 1), size, size);
        // FNV-1a over what was drawn where: any change of frame, method or view changes it
        hash = Math.imul(hash ^ (px & 0xffff), 16777619);
        hash = Math.imul(hash ^ (py & 0xffff), 16777619);
        hash = Math.imul(hash ^ colour, 16777619);
      }
      count += n;
      p.label.textContent = m.title + " (" + n + " points)";
    });
    lastDraw = {count: count, checksum: hash >>> 0};
    slider.value = String(k);
    var f = frames[k];
    frameLabel.textContent = nFrames ? "frame " + f.index + " (" + (k + 1) + " of " + nFrames + "), t = " +
      f.t.toFixed(3) + " s" : "no frames";
  }

  function setFrame(k) {
    view.frame = Math.max(0, Math.min(nFrames - 1, k | 0));
    draw();
  }

  function litPixelCount() {
    // Pixels off the background with the grid hidden: what the points cover on the panels.
    var grid = view.grid, lit = 0;
    view.grid = false;
    draw();
    panels.forEach(function (p) {
      var px = context(p.canvas).getImageData(0, 0, p.canvas.width, p.canvas.height).data;
      for (var i = 0; i < px.length; i += 4)
        if (px[i] !== BACKGROUND[0] || px[i + 1] !== BACKGROUND[1] || px[i + 2] !== BACKGROUND[2]) lit++;
    });
    view.grid = grid;
    draw();
    return lit;
  }

  // ---- controls ----------------------------------------------------------------------------
  function play() {
    if (timer !== null || nFrames < 2) return;
    playButton.textContent = "pause";
    timer = setInterval(function () { setFrame((view.frame + 1) % nFrames); },
                        1000 * DATA.frame_duration / view.speed);
  }
  function pause() {
    if (timer !== null) clearInterval(timer);
    timer = null;
    playButton.textContent = "play";
  }
  playButton.addEventListener("click", function () { if (timer === null) play(); else pause(); });
  slider.addEventListener("input", function () { setFrame(parseInt(slider.value, 10)); });
  speed.addEventListener("change", function () {
    view.speed = parseFloat(speed.value);
    if (timer !== null) { pause(); play(); }
  });

  var drag = null;
  function attachMouse(canvas) {
    canvas.addEventListener("pointerdown", function (e) {
      drag = {x: e.clientX, y: e.clientY, yaw: view.yaw, pitch: view.pitch};
      e.preventDefault();
    });
    canvas.addEventListener("wheel", function (e) {
      view.zoom = Math.max(0.2, Math.min(20, view.zoom * Math.exp(-e.deltaY * 0.0015)));
      e.preventDefault();
      draw();
    }, {passive: false});
    canvas.addEventListener("dblclick", function () {
      view.yaw = PRESETS.side[0]; view.pitch = PRESETS.side[1]; view.zoom = 1;
      draw();
    });
  }
  window.addEventListener("pointermove", function (e) {
    if (!drag) return;
    view.yaw = drag.yaw - (e.clientX - drag.x) * 0.01;
    view.pitch = Math.max(-Math.PI / 2 + 1e-3, Math.min(Math.PI / 2 - 1e-3, drag.pitch + (e.clientY - drag.y) * 0.01));
    draw();
  });
  window.addEventListener("pointerup", function () { drag = null; });
  window.addEventListener("resize", layout);

  window.sprintblurViewer = {
    frameCount: function () { return nFrames; },
    currentFrame: function () { return view.frame; },
    shownMethods: function () { return panels.map(function (p) { return p.method.name; }); },
    drawnPointCount: function () { return lastDraw.count; },
    drawnChecksum: function () { return lastDraw.checksum; },
    litPixelCount: litPixelCount,
    isPlaying: function () { return timer !== null; },
    setFrame: setFrame, play: play, pause: pause
  };

  var start = /frame=(\d+)/.exec(location.hash);
  if (start) view.frame = Math.min(parseInt(start[1], 10), Math.max(nFrames - 1, 0));
  layout();

  // ---- the self-test: the page's own controls, driven as a person would ---------------------
  function selftest() {
    var api = window.sprintblurViewer, steps = [];
    function snap(label) {
      steps.push({label: label, frame: api.currentFrame(), slider: parseInt(slider.value, 10),
                  methods: api.shownMethods(), count: api.drawnPointCount(), checksum: api.drawnChecksum(),
                  lit: api.litPixelCount(), playing: api.isPlaying()});
    }
    function finish() {
      var out = el("pre", {id: "view3d-selftest"});
      out.textContent = JSON.stringify({frames: nFrames, steps: steps, errors: window.sprintblurErrors || []});
      document.body.appendChild(out);
      document.title = "selftest done";
    }
    snap("initial");
    slider.value = String(Math.floor((nFrames - 1) / 2));
    slider.dispatchEvent(new Event("input", {bubbles: true}));
    snap("slider");
    var canvas = panels.length ? panels[0].canvas : null;
    if (canvas) {
      var r = canvas.getBoundingClientRect(), x = r.left + r.width / 2, y = r.top + r.height / 2;
      canvas.dispatchEvent(new PointerEvent("pointerdown", {clientX: x, clientY: y, bubbles: true}));
      window.dispatchEvent(new PointerEvent("pointermove", {clientX: x + 120, clientY: y + 30, bubbles: true}));
      window.dispatchEvent(new PointerEvent("pointerup", {clientX: x + 120, clientY: y + 30, bubbles: true}));
    }
    snap("turned");
    playButton.click();
    setTimeout(function () {
      snap("playing");
      playButton.click();
      snap("paused");
      finish();
    }, 1000 * DATA.frame_duration * 4.5);
  }
  if (/selftest/.test(location.hash)) selftest();
})();
