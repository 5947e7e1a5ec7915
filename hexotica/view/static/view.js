// Hexotica live view: draws what the server computes (hexotica/view/frames.py); no robotics
// here, only scaling and strokes. Frames: REP 103 (x forward, y left, z up), metres, radians.
// What a person reads has one unit per quantity, each labelled, as the drive panel and the
// summaries print them: lengths in m, angles in degrees, the body's command in m/s and rad/s,
// foot speeds in mm/s (the wire's unit), times in s.
"use strict";

(() => {
  const COLORS = {
    bg: "#fbfbf8", grid: "#e6e5de", body: "#3d4f66", hip: "#1f2630", leg: "#59606b",
    footStance: "#1d7a3a", footSwing: "#2f6fb3", support: "rgba(60, 170, 90, 0.22)",
    supportEdge: "#3c9a5a", track: "#c0392b", truth: "#888888", command: "#e08a00",
    target: "#c0392b", ground: "#b9a27a", stance: "#2d3a4a", swing: "#bcd3ee",
    lifted: "#c9c9c9", muted: "#6b7079",
  };
  const PHASE_COLOR = { stance: COLORS.stance, swing: COLORS.swing, lifted: COLORS.lifted };
  const TRACK_STEP = 0.003;  // m, as the server's History

  const $ = (id) => document.getElementById(id);
  const state = {
    hello: null, frame: null, track: [], truth: [], phases: [], window: 12, chosen: 0,
    twists: [],  // [t, command, measured, truth], each [vx, vy, wz] or null: the last window
    frames: 0, replay: null, pending: false,
    labels: [],  // the side view's via-point labels as drawn: {text, x, y} (for tests)
  };
  const WAITING = "waiting for the robot";
  window.hexoticaView = state;  // for tests and the curious

  const query = new URLSearchParams(location.search);
  const token = query.get("token");
  const wsUrl = `${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/ws`
    + (token ? `?token=${encodeURIComponent(token)}` : "");
  let ws = null;

  function connect() {
    ws = new WebSocket(wsUrl);
    ws.onopen = () => { $("conn").textContent = state.frame ? "connected" : `connected, ${WAITING}`; };
    ws.onclose = () => {
      $("conn").textContent = "disconnected";
      state.frame = null;  // what comes after a reconnection is waited for again
      setTimeout(connect, 1000);
    };
    ws.onmessage = (event) => onMessage(JSON.parse(event.data));
  }

  function send(msg) {
    if (ws && ws.readyState === WebSocket.OPEN) ws.send(JSON.stringify(msg));
  }

  function onMessage(msg) {
    switch (msg.type) {
      case "hello": onHello(msg); break;
      case "history":
        state.track = msg.track.map(([t, x, y]) => [x, y]);
        state.truth = msg.truth.map(([t, x, y]) => [x, y]);
        state.phases = msg.phases;
        state.window = msg.window;
        state.twists = msg.twists || [];
        break;
      case "frame": onFrame(msg); break;
      case "status": onStatus(msg); break;
      case "ack": say((msg.command ? describe(msg.command) : "")
                      + (msg.limit ? `  at the limit: ${msg.limit}` : "")); break;
      case "error": say(msg.message, true); break;
      case "end": say("the run has ended"); $("conn").textContent = "ended"; break;
      default: break;
    }
  }

  function say(text, error = false) {
    const el = $("message");
    el.textContent = text;
    el.className = error ? "line error" : "line";
  }

  function describe(cmd) {
    if (cmd.kind === "drive") {
      const t = cmd.twist;
      return `drive vx ${t.vx} m/s, vy ${t.vy} m/s, wz ${t.wz} rad/s`;
    }
    return cmd.kind === "gait" ? `gait ${cmd.gait}` : cmd.kind;
  }

  function onHello(hello) {
    state.hello = hello;
    if (!state.frame) {
      $("conn").textContent = `connected, ${WAITING}`;
      drawWaiting();
    }
    $("mode").textContent = hello.mode;
    const choice = $("leg-choice");
    choice.replaceChildren(...hello.legs.map((name, i) => new Option(name, String(i))));
    choice.value = String(state.chosen);
    $("live-controls").hidden = hello.mode !== "live";
    $("replay-controls").hidden = hello.mode !== "replay";
    if (hello.mode === "replay") {
      const seek = $("seek");
      seek.min = String(hello.start);
      seek.max = String(hello.end);
      $("replay-speed").replaceChildren(...hello.speeds.map((s) => new Option(`${s}x`, String(s))));
      $("replay-speed").value = "1";
    }
    const body = $("legs");
    body.replaceChildren(...hello.legs.map((name) => {
      const row = document.createElement("tr");
      row.innerHTML = "<td></td><td></td><td></td><td></td><td></td><td></td><td></td>";
      row.cells[0].textContent = name;
      return row;
    }));
  }

  function onFrame(f) {
    if (!state.frame) $("conn").textContent = "connected";
    state.frame = f;
    state.frames += 1;
    const last = state.track[state.track.length - 1];
    if (!last || Math.hypot(f.pose.x - last[0], f.pose.y - last[1]) >= TRACK_STEP) {
      state.track.push([f.pose.x, f.pose.y]);
    }
    if (f.sim) {
      const lt = state.truth[state.truth.length - 1];
      const p = f.sim.pose;
      if (!lt || Math.hypot(p.x - lt[0], p.y - lt[1]) >= TRACK_STEP) state.truth.push([p.x, p.y]);
    }
    const phases = f.legs.map((leg) => leg.phase);
    const lp = state.phases[state.phases.length - 1];
    if (!lp || lp[1].join() !== phases.join()) state.phases.push([f.t, phases]);
    while (state.phases.length > 1 && state.phases[1][0] < f.t - state.window) state.phases.shift();
    const tw = f.twist;
    state.twists.push([f.t, components(f.command), components(tw.measured), components(tw.truth)]);
    while (state.twists.length && state.twists[0][0] < f.t - state.window) state.twists.shift();
    if (f.replay) onStatus(f.replay);
    updateText(f);
    if (!state.pending) {
      state.pending = true;
      requestAnimationFrame(() => { state.pending = false; draw(); });
    }
  }

  const components = (t) => (t ? [t.vx, t.vy, t.wz] : null);

  function onStatus(s) {
    state.replay = s;
    $("btn-play").textContent = s.playing ? "pause" : "play";
    if (document.activeElement !== $("seek")) $("seek").value = String(s.t);
  }

  const fmt = (v, n = 3) => (v === null || v === undefined ? "-" : Number(v).toFixed(n));
  const signed = (v, n) => (v === null || v === undefined ? "-"
    : `${v >= 0 ? "+" : ""}${Number(v).toFixed(n)}`);
  const degrees = (rad) => (rad === null || rad === undefined ? null : (rad * 180) / Math.PI);

  // one row of the twist table: vx, vy (m/s) and wz (rad/s), "-" while not measured
  function twistRow(prefix, t) {
    $(`${prefix}-vx`).textContent = t ? fmt(t.vx) : "-";
    $(`${prefix}-vy`).textContent = t ? fmt(t.vy) : "-";
    $(`${prefix}-wz`).textContent = t ? fmt(t.wz) : "-";
  }

  function updateText(f) {
    $("sim-time").textContent = f.t.toFixed(2);
    $("gait").textContent = f.gait;
    $("walking").textContent = f.walking ? "walking" : "standing";
    $("steps").textContent = String(f.steps);
    $("cycles").textContent = String(f.cycles);
    twistRow("cmd", f.command);
    const tw = f.twist;  // measured by the server (odometry, and the simulation's truth)
    $("twist-window").textContent = tw.window === null ? "-" : String(tw.window);
    twistRow("meas", tw.measured);
    $("truth-row").hidden = !f.sim;
    twistRow("true", tw.truth);
    $("stance-speed").textContent = fmt(f.speed, 0);
    let pose = `odometry x ${signed(f.pose.x, 3)} m, y ${signed(f.pose.y, 3)} m, heading `
      + `${signed(degrees(f.pose.heading), 1)} deg`;
    if (f.sim) {
      pose += `; simulated feet x ${signed(f.sim.pose.x, 3)} m, y ${signed(f.sim.pose.y, 3)} m, `
        + `heading ${signed(degrees(f.sim.pose.heading), 1)} deg; stability margin `
        + `${fmt(f.sim.stability_margin, 3)} m`;
      const b = f.sim.body;  // with --physics: the physical body
      if (b) {
        pose += `; body height ${fmt(b.height, 3)} m, roll ${signed(degrees(b.roll), 1)} deg, `
          + `pitch ${signed(degrees(b.pitch), 1)} deg, fastest slip `
          + `${b.slip === null ? "-" : fmt(b.slip * 1000, 0)} mm/s`
          + (b.on_floor ? "; THE BODY IS ON THE FLOOR" : "");
      }
    }
    const bp = f.body_pose;  // the standing body, posed over its feet (pose_body)
    if (bp) {
      pose += `; body posed x ${signed(bp.x, 3)} m, y ${signed(bp.y, 3)} m, `
        + `yaw ${signed(degrees(bp.yaw), 1)} deg over the nominal stance`;
    }
    $("pose").textContent = pose;
    const rows = $("legs").rows;
    f.legs.forEach((leg, i) => {
      const row = rows[i];
      if (!row) return;
      const cells = row.cells;
      cells[1].textContent = leg.enabled ? leg.phase : `${leg.phase} (disabled)`;
      cells[1].className = leg.phase;
      cells[2].textContent = leg.via === null ? "-" : String(leg.via);
      cells[3].textContent = leg.in_position ? "yes" : "no";
      cells[4].textContent = `${signed(degrees(leg.alpha), 0)} deg`;
      cells[5].textContent = `${leg.speed} mm/s`;
      const err = f.errors[i];
      cells[6].textContent = err ? `${leg.error.severity} ${err} (joint ${leg.error.angle})` : "none";
      cells[6].className = err ? "err" : "";
    });
    const b = f.bus;
    $("bus").textContent = `${b.requests} requests, ${b.replies} replies, ${b.retries} retries, `
      + `${b.timeouts} timeouts, ${b.naks} NAKs, ${b.unreachable} unreachable, `
      + `${b.broadcasts} broadcasts; round trip p50 ${fmt(b.rtt_p50_ms, 2)} ms, `
      + `p99 ${fmt(b.rtt_p99_ms, 2)} ms; gait lateness p99 ${fmt(f.lateness_p99_ms, 2)} ms`;
  }

  // -- drawing ----------------------------------------------------------------------------------

  function draw() {
    const f = state.frame;
    if (!f || !state.hello) return;
    drawTop(f);
    drawSide(f);
    drawGait(f);
    drawTwist(f);
  }

  function drawWaiting() {
    ["top", "side", "gait-diagram", "twist-plot"].forEach((id) => {
      const cv = $(id);
      const g = cv.getContext("2d");
      g.fillStyle = COLORS.bg; g.fillRect(0, 0, cv.width, cv.height);
      g.fillStyle = COLORS.muted; g.font = "14px sans-serif"; g.textAlign = "center";
      g.fillText(`${WAITING}...`, cv.width / 2, cv.height / 2);
      g.textAlign = "start";
    });
  }

  // A tick step of 1, 2 or 5 times a power of ten giving marks at least `px` pixels apart
  function tickStep(scale, px) {
    const raw = px / scale;
    const p = 10 ** Math.floor(Math.log10(raw));
    return [1, 2, 5, 10].map((k) => k * p).find((s) => s >= raw);
  }
  const tickText = (v, step) => (Math.abs(v) < step / 2 ? "0" : v.toFixed(Math.max(0, -Math.floor(Math.log10(step) + 1e-9))));

  function drawTop(f) {
    const cv = $("top");
    const g = cv.getContext("2d");
    const W = cv.width, H = cv.height;
    const scale = Math.min(W, H) / 0.75;  // px per metre: 0.75 m across
    const bx = f.pose.x, by = f.pose.y, th = f.pose.heading;
    const cx = W / 2, cy = H / 2;
    // world (x forward = up, y left = left) -> screen, the view following the body
    const sx = (x, y) => cx - (y - by) * scale;
    const sy = (x, y) => cy - (x - bx) * scale;
    const cos = Math.cos(th), sin = Math.sin(th);
    const world = (p) => [bx + cos * p[0] - sin * p[1], by + sin * p[0] + cos * p[1]];
    const screen = (p) => { const [x, y] = world(p); return [sx(x, y), sy(x, y)]; };

    g.fillStyle = COLORS.bg;
    g.fillRect(0, 0, W, H);
    // a 10 cm grid fixed in the world, so the motion shows
    g.strokeStyle = COLORS.grid;
    g.lineWidth = 1;
    const half = 0.75;
    for (let k = Math.floor((bx - half) * 10); k <= Math.ceil((bx + half) * 10); k++) {
      const y = sy(k / 10, 0);
      g.beginPath(); g.moveTo(0, y); g.lineTo(W, y); g.stroke();
    }
    for (let k = Math.floor((by - half) * 10); k <= Math.ceil((by + half) * 10); k++) {
      const x = sx(0, k / 10);
      g.beginPath(); g.moveTo(x, 0); g.lineTo(x, H); g.stroke();
    }
    // the grid's world coordinates along the edges (m), and the world axes in the corner
    g.fillStyle = COLORS.muted; g.font = "10px sans-serif";
    for (let k = Math.floor((bx - half) * 10); k <= Math.ceil((bx + half) * 10); k++) {
      const y = sy(k / 10, 0);
      if (y > 28 && y < H - 40) g.fillText(tickText(k / 10, 0.1), 3, y - 2);
    }
    for (let k = Math.floor((by - half) * 10); k <= Math.ceil((by + half) * 10); k++) {
      const x = sx(0, k / 10);
      if (x > 30 && x < W - 90) g.fillText(tickText(k / 10, 0.1), x + 2, H - 4);
    }
    g.fillText("x (m)", 3, 12);
    g.fillText("y (m)", W - 118, H - 4);
    axes(g, W - 40, 52, "x", "y");
    polyline(g, state.truth, sx, sy, COLORS.truth, [4, 4]);
    polyline(g, state.track, sx, sy, COLORS.track, []);

    // support polygon of the feet on the ground
    if (f.support.length >= 3) {
      g.beginPath();
      f.support.forEach((i, k) => {
        const [x, y] = screen(f.feet[i]);
        if (k === 0) g.moveTo(x, y); else g.lineTo(x, y);
      });
      g.closePath();
      g.fillStyle = COLORS.support;
      g.fill();
      g.strokeStyle = COLORS.supportEdge;
      g.lineWidth = 1.5;
      g.stroke();
    }
    // body
    const L = state.hello.body.length / 2, Wd = state.hello.body.width / 2;
    g.beginPath();
    [[L, Wd], [L, -Wd], [-L, -Wd], [-L, Wd]].forEach((p, k) => {
      const [x, y] = screen(p);
      if (k === 0) g.moveTo(x, y); else g.lineTo(x, y);
    });
    g.closePath();
    g.fillStyle = COLORS.body;
    g.fill();
    // a posed body: the nominal stance's body outline (where pose 0 puts it), dashed
    const bp = f.body_pose;
    if (bp && (bp.x || bp.y || bp.yaw)) {
      const c0 = Math.cos(bp.yaw), s0 = Math.sin(bp.yaw);
      const home = (p) => [c0 * (p[0] - bp.x) + s0 * (p[1] - bp.y),
                           -s0 * (p[0] - bp.x) + c0 * (p[1] - bp.y)];
      g.beginPath();
      [[L, Wd], [L, -Wd], [-L, -Wd], [-L, Wd]].forEach((p, k) => {
        const [x, y] = screen(home(p));
        if (k === 0) g.moveTo(x, y); else g.lineTo(x, y);
      });
      g.closePath();
      g.setLineDash([5, 4]); g.strokeStyle = COLORS.hip; g.lineWidth = 1.5; g.stroke();
      g.setLineDash([]);
    }
    // heading mark
    const [nx, ny] = screen([L * 0.9, 0]);
    const [mx, my] = screen([L * 0.4, 0]);
    g.strokeStyle = "#ffffff";
    g.lineWidth = 3;
    g.beginPath(); g.moveTo(mx, my); g.lineTo(nx, ny); g.stroke();
    // legs: hip to foot, the foot filled when on the ground
    state.hello.hips.forEach((h, i) => {
      const foot = f.feet[i];
      if (!foot) return;
      const [hx, hy] = screen(h);
      const [fx, fy] = screen(foot);
      g.strokeStyle = i === state.chosen ? COLORS.command : COLORS.leg;
      g.lineWidth = 4;
      g.beginPath(); g.moveTo(hx, hy); g.lineTo(fx, fy); g.stroke();
      g.fillStyle = COLORS.hip;
      g.beginPath(); g.arc(hx, hy, 4, 0, 2 * Math.PI); g.fill();
      g.beginPath(); g.arc(fx, fy, 6, 0, 2 * Math.PI);
      if (f.ground[i]) {
        g.fillStyle = COLORS.footStance; g.fill();
      } else {
        g.strokeStyle = COLORS.footSwing; g.lineWidth = 2; g.stroke();
      }
      // the via point last commanded, when the true foot is drawn
      if (f.sim) {
        const [tx, ty] = screen(f.feet_commanded[i]);
        g.strokeStyle = COLORS.target; g.lineWidth = 1;
        g.beginPath(); g.moveTo(tx - 4, ty); g.lineTo(tx + 4, ty);
        g.moveTo(tx, ty - 4); g.lineTo(tx, ty + 4); g.stroke();
      }
    });
    // the command: velocity arrow (1 s ahead) and the turn rate as an arc
    const c = f.command;
    if (c.vx || c.vy) {
      const [ax, ay] = screen([0, 0]);
      const [ex, ey] = screen([c.vx * 2, c.vy * 2]);
      arrow(g, ax, ay, ex, ey, COLORS.command);
    }
    if (c.wz) {
      const [ox, oy] = screen([0, 0]);
      const r = 0.2 * scale;
      const start = -Math.PI / 2 - th;
      const sweep = -c.wz * 1.5;
      g.strokeStyle = COLORS.command; g.lineWidth = 3;
      g.beginPath(); g.arc(ox, oy, r, Math.min(start, start + sweep), Math.max(start, start + sweep));
      g.stroke();
    }
    // scale bar
    g.fillStyle = COLORS.hip; g.font = "12px sans-serif";
    g.fillRect(40, H - 26, 0.1 * scale, 3);
    g.fillText("0.1 m (grid)", 40, H - 32);
  }

  // world axes as REP 103 draws them from above: x forward (up the screen), y left
  function axes(g, x0, y0, up, left) {
    const n = 30;
    arrow(g, x0, y0, x0, y0 - n, COLORS.hip, 1.5, 6);
    arrow(g, x0, y0, x0 - n, y0, COLORS.hip, 1.5, 6);
    g.fillStyle = COLORS.hip; g.font = "12px sans-serif";
    g.fillText(up, x0 + 4, y0 - n + 4);
    g.fillText(left, x0 - n - 2, y0 + 14);
  }

  function polyline(g, pts, sx, sy, color, dash) {
    if (pts.length < 2) return;
    g.strokeStyle = color; g.lineWidth = 2; g.setLineDash(dash);
    g.beginPath();
    pts.forEach(([x, y], k) => { if (k === 0) g.moveTo(sx(x, y), sy(x, y)); else g.lineTo(sx(x, y), sy(x, y)); });
    g.stroke();
    g.setLineDash([]);
  }

  function arrow(g, x0, y0, x1, y1, color, width = 3, head = 10) {
    const a = Math.atan2(y1 - y0, x1 - x0);
    g.strokeStyle = color; g.fillStyle = color; g.lineWidth = width;
    g.beginPath(); g.moveTo(x0, y0); g.lineTo(x1, y1); g.stroke();
    g.beginPath(); g.moveTo(x1, y1);
    g.lineTo(x1 - head * Math.cos(a - 0.4), y1 - head * Math.sin(a - 0.4));
    g.lineTo(x1 - head * Math.cos(a + 0.4), y1 - head * Math.sin(a + 0.4));
    g.closePath(); g.fill();
  }

  function drawSide(f) {
    const cv = $("side");
    const g = cv.getContext("2d");
    const W = cv.width, H = cv.height;
    g.fillStyle = COLORS.bg; g.fillRect(0, 0, W, H);
    const geo = state.hello.geometry;
    const reach = geo.coxa + geo.length_1 + geo.length_2;
    const scale = Math.min(W / (reach * 1.6), H / (reach * 1.25));
    const ox = W * 0.18, oy = H * 0.35;
    const px = (p) => [ox + p[0] * scale, oy - p[1] * scale];
    const i = state.chosen;
    const s = f.side[i];
    if (!s) return;
    // scales: r outward from the hip axis, z up, both in m, the hip axis at 0
    const step = tickStep(scale, 40);
    g.font = "10px sans-serif"; g.lineWidth = 1;
    for (let r = Math.ceil(-ox / scale / step) * step; ox + r * scale < W; r += step) {
      const x = ox + r * scale;
      g.strokeStyle = COLORS.grid; g.beginPath(); g.moveTo(x, 0); g.lineTo(x, H - 22); g.stroke();
      g.fillStyle = COLORS.muted; g.fillText(tickText(r, step), x + 2, H - 24);
    }
    for (let z = Math.ceil((oy - H + 22) / scale / step) * step; oy - z * scale > 8; z += step) {
      const y = oy - z * scale;
      g.strokeStyle = COLORS.grid; g.beginPath(); g.moveTo(0, y); g.lineTo(W, y); g.stroke();
      g.fillStyle = COLORS.muted; g.fillText(tickText(z, step), W - 30, y - 2);
    }
    g.fillStyle = COLORS.muted;
    g.fillText("r (m), outward from the hip", W - 150, H - 12);
    g.fillText("z (m)", W - 30, 10);
    // the ground at the stance height of the via points
    const groundZ = Math.min(...state.hello.via_points.map((p) => p[1]));
    g.strokeStyle = COLORS.ground; g.lineWidth = 2;
    const [, gy] = px([0, groundZ]);
    g.beginPath(); g.moveTo(0, gy); g.lineTo(W, gy); g.stroke();
    // body stub and via points; in this plane the stance pair (0, 1) and the raised pair
    // (2, 3) fall on one point each (they differ only along the stroke): one label per point
    g.fillStyle = COLORS.body; g.fillRect(0, oy - 8, ox, 16);
    const spots = [];
    state.hello.via_points.forEach((p, k) => {
      const [x, y] = px(p);
      const near = spots.find((q) => Math.hypot(q.x - x, q.y - y) < 12);
      if (near) near.names.push(k); else spots.push({ x, y, names: [k] });
    });
    state.labels = spots.map((q) => ({ text: q.names.join("/"), x: q.x + 5, y: q.y - 5 }));
    g.fillStyle = COLORS.muted; g.font = "11px sans-serif";
    spots.forEach((q) => { g.beginPath(); g.arc(q.x, q.y, 2.5, 0, 2 * Math.PI); g.fill(); });
    state.labels.forEach((l) => g.fillText(l.text, l.x, l.y));
    const pts = [[0, 0], s.femur, s.knee, s.foot].map(px);
    g.strokeStyle = COLORS.leg; g.lineWidth = 6; g.lineCap = "round";
    g.beginPath(); pts.forEach(([x, y], k) => (k === 0 ? g.moveTo(x, y) : g.lineTo(x, y))); g.stroke();
    g.lineCap = "butt";
    g.fillStyle = COLORS.hip;
    pts.slice(0, 3).forEach(([x, y]) => { g.beginPath(); g.arc(x, y, 5, 0, 2 * Math.PI); g.fill(); });
    const [fx, fy] = pts[3];
    g.beginPath(); g.arc(fx, fy, 6, 0, 2 * Math.PI);
    g.fillStyle = f.ground[i] ? COLORS.footStance : COLORS.footSwing; g.fill();
    const [tx, ty] = px(s.target);
    g.strokeStyle = COLORS.target; g.lineWidth = 1.5;
    g.beginPath(); g.moveTo(tx - 6, ty); g.lineTo(tx + 6, ty); g.moveTo(tx, ty - 6); g.lineTo(tx, ty + 6);
    g.stroke();
    const leg = f.legs[i];
    g.fillStyle = COLORS.hip; g.font = "12px sans-serif";
    g.fillText(`${leg.name}: ${leg.phase}, via ${leg.via === null ? "-" : leg.via}`, 8, H - 8);
    g.fillStyle = COLORS.hip;
  }

  function drawGait(f) {
    const cv = $("gait-diagram");
    const g = cv.getContext("2d");
    const W = cv.width, H = cv.height;
    g.fillStyle = COLORS.bg; g.fillRect(0, 0, W, H);
    const names = state.hello.legs;
    const left = 92, top = 6, rowH = (H - top - 18) / names.length;
    const t1 = f.t, t0 = t1 - state.window;
    const tx = (t) => left + ((t - t0) / state.window) * (W - left - 6);
    g.font = "11px sans-serif";
    names.forEach((name, i) => {
      g.fillStyle = i === state.chosen ? COLORS.command : COLORS.hip;
      g.fillText(name, 4, top + rowH * i + rowH * 0.7);
    });
    const ph = state.phases;
    for (let k = 0; k < ph.length; k++) {
      const a = Math.max(ph[k][0], t0);
      const b = k + 1 < ph.length ? ph[k + 1][0] : t1;
      if (b <= t0) continue;
      ph[k][1].forEach((p, i) => {
        const color = PHASE_COLOR[p];
        if (!color) return;
        g.fillStyle = color;
        g.fillRect(tx(a), top + rowH * i + 2, Math.max(1, tx(b) - tx(a)), rowH - 4);
      });
    }
    timeAxis(g, tx, t0, t1, H);
  }

  // whole seconds of run time along the bottom of a strip chart of height H
  function timeAxis(g, tx, t0, t1, H) {
    g.fillStyle = COLORS.hip;
    for (let s = Math.ceil(t0); s <= t1; s++) {
      const x = tx(s);
      g.fillRect(x, H - 16, 1, 4);
      if (s % 2 === 0) g.fillText(`${s}`, x - 4, H - 2);
    }
    g.fillText("t (s)", 4, H - 2);
  }

  // the last window of the twist: one strip each for vx, vy (m/s) and wz (rad/s); the command
  // (orange), the odometry's measurement (red) and, in a simulation, the true one (grey, dashed)
  function drawTwist(f) {
    const cv = $("twist-plot");
    const g = cv.getContext("2d");
    const W = cv.width, H = cv.height;
    g.fillStyle = COLORS.bg; g.fillRect(0, 0, W, H);
    const left = 92, top = 16, bottom = 18, stripH = (H - top - bottom) / 3;
    const t1 = f.t, t0 = t1 - state.window;
    const tx = (t) => left + ((t - t0) / state.window) * (W - left - 6);
    const log = state.twists;
    const series = [[1, COLORS.command, 2, []], [2, COLORS.track, 2, []], [3, COLORS.truth, 1.5, [5, 4]]];
    g.font = "11px sans-serif";
    ["vx (m/s)", "vy (m/s)", "wz (rad/s)"].forEach((label, k) => {
      let big = k < 2 ? 0.02 : 0.2;  // the scale: at least 2 cm/s, 0.2 rad/s
      for (const e of log) {
        for (const [j] of series) if (e[j] && e[j][k] !== null) big = Math.max(big, Math.abs(e[j][k]));
      }
      big *= 1.1;
      const mid = top + stripH * (k + 0.5);
      const ty = (v) => mid - (v / big) * (stripH / 2 - 2);
      g.fillStyle = COLORS.grid; g.fillRect(left, Math.round(mid), W - left - 6, 1);
      g.fillStyle = COLORS.hip;
      g.fillText(label, 4, mid + 4);
      g.fillStyle = COLORS.muted;
      g.fillText(`\u00b1${big.toFixed(k < 2 ? 3 : 2)}`, 4, mid + 16);
      for (const [j, color, width, dash] of series) {
        g.strokeStyle = color; g.lineWidth = width; g.setLineDash(dash);
        g.beginPath();
        let drawing = false;
        for (const e of log) {
          const v = e[j] ? e[j][k] : null;
          if (v === null || e[0] < t0) { drawing = false; continue; }
          if (drawing) g.lineTo(tx(e[0]), ty(v)); else g.moveTo(tx(e[0]), ty(v));
          drawing = true;
        }
        g.stroke();
      }
      g.setLineDash([]);
    });
    g.fillStyle = COLORS.command; g.fillText("commanded", left, 11);
    g.fillStyle = COLORS.track; g.fillText("measured (odometry)", left + 75, 11);
    if (f.sim) { g.fillStyle = COLORS.truth; g.fillText("true (simulation)", left + 200, 11); }
    timeAxis(g, tx, t0, t1, H);
  }

  // -- controls ---------------------------------------------------------------------------------

  document.querySelectorAll("button[data-action]").forEach((b) => {
    b.addEventListener("click", () => send({ type: "action", action: b.dataset.action }));
  });
  $("leg-choice").addEventListener("change", (e) => { state.chosen = Number(e.target.value); draw(); });
  $("btn-play").addEventListener("click", () => send({ type: "toggle" }));
  $("seek").addEventListener("change", (e) => send({ type: "seek", t: Number(e.target.value) }));
  $("replay-speed").addEventListener("change",
    (e) => send({ type: "speed", value: Number(e.target.value) }));

  document.addEventListener("keydown", (e) => {
    if (!state.hello || e.ctrlKey || e.metaKey || e.altKey) return;
    if (e.target instanceof HTMLSelectElement || e.target instanceof HTMLInputElement) return;
    if (state.hello.mode === "replay") {
      const t = state.replay ? state.replay.t : 0;
      if (e.key === " ") send({ type: "toggle" });
      else if (e.key === "ArrowLeft") send({ type: "seek", t: t - 5 });
      else if (e.key === "ArrowRight") send({ type: "seek", t: t + 5 });
      else return;
    } else {
      if (!(e.key in state.hello.keys) || state.hello.keys[e.key] === "quit") return;
      send({ type: "key", key: e.key });
    }
    e.preventDefault();
  });

  connect();
})();
