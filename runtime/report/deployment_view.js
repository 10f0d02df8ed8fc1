/* The report's 3-D view of the deployment (solardeploy, runtime/report/deployment_view.py): boxes moved
 * by the run's frames, drawn on a 2-D canvas (orthographic, painter's order, Lambert shading).
 * No library, no network. window.deploymentView exposes the kinematics for tests. */
(function () {
  "use strict";
  var data = JSON.parse(document.getElementById("deployment-data").textContent);
  var canvas = document.getElementById("deployment-view");
  var line = document.getElementById("deployment-timeline");
  var ctx = canvas.getContext("2d");
  var slider = document.getElementById("dv-time");
  var play = document.getElementById("dv-play");
  var speed = document.getElementById("dv-speed");
  var pick = document.getElementById("dv-scenario");
  var clock = document.getElementById("dv-clock");
  var names = Object.keys(data.scenarios);
  var state = {scenario: names[0], frame: 0, playing: false, yaw: -0.9, pitch: 0.45, last: null, simT: 0};

  function mul(a, b) {  /* 3x3 row-major arrays */
    var o = [], i, j;
    for (i = 0; i < 3; i++) for (j = 0; j < 3; j++)
      o.push(a[3 * i] * b[j] + a[3 * i + 1] * b[3 + j] + a[3 * i + 2] * b[6 + j]);
    return o;
  }
  function apply(m, v) {
    return [m[0] * v[0] + m[1] * v[1] + m[2] * v[2], m[3] * v[0] + m[4] * v[1] + m[5] * v[2],
            m[6] * v[0] + m[7] * v[1] + m[8] * v[2]];
  }
  function axisRotation(a, ang) {  /* Rodrigues: cos I + sin [a]x + (1 - cos) a a^T */
    var c = Math.cos(ang), s = Math.sin(ang), t = 1 - c;
    return [c + t * a[0] * a[0], t * a[0] * a[1] - s * a[2], t * a[0] * a[2] + s * a[1],
            t * a[1] * a[0] + s * a[2], c + t * a[1] * a[1], t * a[1] * a[2] - s * a[0],
            t * a[2] * a[0] - s * a[1], t * a[2] * a[1] + s * a[0], c + t * a[2] * a[2]];
  }
  function quatRotation(q) {  /* (w, x, y, z), bus to N */
    var n = Math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    var w = q[0] / n, x = q[1] / n, y = q[2] / n, z = q[3] / n;
    return [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)];
  }
  function poses(name, frame) {  /* each body's origin in N and rotation body -> N */
    var s = data.scenarios[name], out = [], k;
    for (k = 0; k < data.bodies.length; k++) {
      var b = data.bodies[k];
      if (b.parent < 0) { out.push({p: s.r[frame].slice(), R: quatRotation(s.quat[frame])}); continue; }
      var parent = out[b.parent], off = apply(parent.R, b.offset);
      out.push({p: [parent.p[0] + off[0], parent.p[1] + off[1], parent.p[2] + off[2]],
                R: mul(parent.R, axisRotation(b.axis, s.theta[frame][b.hinge] - b.deployed))});
    }
    return out;
  }
  function corner(body, pose, i) {  /* corner i: the signs of i's bits 0, 1, 2 (0: minus) */
    var b = data.bodies[body];
    var local = [b.center[0] + (i & 1 ? 1 : -1) * b.half[0], b.center[1] + (i & 2 ? 1 : -1) * b.half[1],
                 b.center[2] + (i & 4 ? 1 : -1) * b.half[2]];
    var w = apply(pose.R, local);
    return [pose.p[0] + w[0], pose.p[1] + w[1], pose.p[2] + w[2]];
  }
  var FACES = [[0, 2, 6, 4], [1, 5, 7, 3], [0, 4, 5, 1], [2, 3, 7, 6], [0, 1, 3, 2], [4, 6, 7, 5]];
  function colour(body, light) {
    var name = data.bodies[body].name, base = name === "bus" ? [190, 160, 90] :
      (name.indexOf("yoke") >= 0 ? [120, 120, 130] : [40, 70, 150]);
    var f = 0.35 + 0.65 * light;
    return "rgb(" + Math.round(base[0] * f) + "," + Math.round(base[1] * f) + "," + Math.round(base[2] * f) + ")";
  }
  function camera() {  /* view rotation: yaw about N z, then pitch */
    var cy = Math.cos(state.yaw), sy = Math.sin(state.yaw), cp = Math.cos(state.pitch), sp = Math.sin(state.pitch);
    return [cy, sy, 0, -sy * sp, cy * sp, cp, sy * cp, -cy * cp, sp];  /* rows: screen x, screen y, depth */
  }
  var bounds = (function () {  /* the scene's box over every frame: a fixed view while it plays */
    var lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity], n, f, k, i, a;
    for (n = 0; n < names.length; n++) {
      var s = data.scenarios[names[n]];
      for (f = 0; f < s.t.length; f += Math.max(1, Math.floor(s.t.length / 20))) {
        var ps = poses(names[n], f);
        for (k = 0; k < ps.length; k++) for (i = 0; i < 8; i++) {
          var c = corner(k, ps[k], i);
          for (a = 0; a < 3; a++) { lo[a] = Math.min(lo[a], c[a]); hi[a] = Math.max(hi[a], c[a]); }
        }
      }
    }
    var mid = [0, 1, 2].map(function (j) { return (lo[j] + hi[j]) / 2; });
    var half = Math.sqrt([0, 1, 2].reduce(function (acc, j) { return acc + Math.pow((hi[j] - lo[j]) / 2, 2); }, 0));
    return {mid: mid, half: half || 1};
  })();
  function draw() {
    var s = data.scenarios[state.scenario], ps = poses(state.scenario, state.frame), view = camera();
    var scale = 0.48 * Math.min(canvas.width, canvas.height) / bounds.half, polys = [], k, f, i;
    for (k = 0; k < ps.length; k++) {
      var pts = [];
      for (i = 0; i < 8; i++) {
        var c = corner(k, ps[k], i);
        pts.push(apply(view, [c[0] - bounds.mid[0], c[1] - bounds.mid[1], c[2] - bounds.mid[2]]));
      }
      for (f = 0; f < 6; f++) {
        var q = FACES[f].map(function (j) { return pts[j]; });
        var ux = q[1][0] - q[0][0], uy = q[1][1] - q[0][1], uz = q[1][2] - q[0][2];
        var vx = q[3][0] - q[0][0], vy = q[3][1] - q[0][1], vz = q[3][2] - q[0][2];
        var nx = uy * vz - uz * vy, ny = uz * vx - ux * vz, nz = ux * vy - uy * vx;
        var norm = Math.sqrt(nx * nx + ny * ny + nz * nz) || 1;
        var depth = (q[0][2] + q[1][2] + q[2][2] + q[3][2]) / 4;
        polys.push({q: q, depth: depth, light: Math.abs(0.3 * nx + 0.5 * ny - 0.8 * nz) / norm, body: k});
      }
    }
    polys.sort(function (a, b) { return b.depth - a.depth; });
    ctx.fillStyle = "#f4f6fa";
    ctx.fillRect(0, 0, canvas.width, canvas.height);
    for (i = 0; i < polys.length; i++) {
      var pq = polys[i].q;
      ctx.beginPath();
      ctx.moveTo(canvas.width / 2 + scale * pq[0][0], canvas.height / 2 - scale * pq[0][1]);
      for (f = 1; f < 4; f++) ctx.lineTo(canvas.width / 2 + scale * pq[f][0], canvas.height / 2 - scale * pq[f][1]);
      ctx.closePath();
      ctx.fillStyle = colour(polys[i].body, polys[i].light);
      ctx.fill();
      ctx.strokeStyle = "rgba(0,0,0,0.35)";
      ctx.stroke();
    }
    clock.textContent = "t = " + s.t[state.frame].toFixed(2) + " s";
    ctx.fillStyle = "#222";
    ctx.font = "14px sans-serif";
    ctx.fillText(s.title + "   t = " + s.t[state.frame].toFixed(2) + " s", 10, 20);
  }
  function timeline() {
    var s = data.scenarios[state.scenario], lc = line.getContext("2d"), end = s.t[s.t.length - 1] || 1, i;
    lc.clearRect(0, 0, line.width, line.height);
    lc.fillStyle = "#ddd";
    lc.fillRect(0, 8, line.width, 2);
    for (i = 0; i < s.events.length; i++) {
      var e = s.events[i], xpix = line.width * e.t / end;
      lc.fillStyle = e.kind === "engaged" ? "#06600a" : "#b00000";
      lc.fillRect(xpix - 1, 2, 2, 14);
    }
  }
  function select(name) {
    state.scenario = name;
    slider.max = String(data.scenarios[name].t.length - 1);
    state.frame = Math.min(state.frame, data.scenarios[name].t.length - 1);
    slider.value = String(state.frame);
    state.simT = data.scenarios[name].t[state.frame];
    timeline();
    draw();
  }
  function tick(now) {
    if (!state.playing) { state.last = null; return; }
    var s = data.scenarios[state.scenario];
    if (state.last !== null) state.simT += (now - state.last) / 1000 * parseFloat(speed.value);
    state.last = now;
    if (state.simT >= s.t[s.t.length - 1]) { state.simT = s.t[s.t.length - 1]; state.playing = false; play.textContent = "play"; }
    while (state.frame + 1 < s.t.length && s.t[state.frame + 1] <= state.simT) state.frame++;
    slider.value = String(state.frame);
    draw();
    if (state.playing) window.requestAnimationFrame(tick);
  }
  play.addEventListener("click", function () {
    var s = data.scenarios[state.scenario];
    state.playing = !state.playing;
    play.textContent = state.playing ? "pause" : "play";
    if (state.playing) {
      if (state.frame >= s.t.length - 1) { state.frame = 0; }
      state.simT = s.t[state.frame];
      window.requestAnimationFrame(tick);
    }
  });
  slider.addEventListener("input", function () {
    state.frame = parseInt(slider.value, 10);
    state.simT = data.scenarios[state.scenario].t[state.frame];
    draw();
  });
  pick.addEventListener("change", function () { select(pick.value); });
  var drag = null;
  canvas.addEventListener("mousedown", function (e) { drag = [e.clientX, e.clientY]; });
  window.addEventListener("mouseup", function () { drag = null; });
  canvas.addEventListener("mousemove", function (e) {
    if (!drag) return;
    state.yaw += (e.clientX - drag[0]) * 0.01;
    state.pitch = Math.max(-1.5, Math.min(1.5, state.pitch + (e.clientY - drag[1]) * 0.01));
    drag = [e.clientX, e.clientY];
    draw();
  });
  window.deploymentView = {
    data: data,
    corner: function (name, frame, body, i) { return corner(body, poses(name, frame)[body], i); },
    setFrame: function (frame) { slider.value = String(frame); slider.dispatchEvent(new Event("input")); },
    select: select
  };
  select(names[0]);
})();
