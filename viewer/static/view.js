// UTSim live view: a top-down canvas map of one run, fed by /ws (scene JSON once, then binary frames).
// Frame layout: viewer/frames.py. No dependencies.
"use strict";
(function () {
  const HEADER_BYTES = 48;
  const BUFFER_BYTES = 64 * 1024 * 1024;   // frames kept for pause / replay speed
  const TRAIL_PERIOD_S = 1.0;
  const TRAIL_POINTS = 60;
  const MAX_TRAILED = 500;                 // beyond this many UAVs only the selected one has a trail
  const HIT_PX = 12;
  const PIXEL_MARKERS = 1500;
  const LABEL_PX = 11;                     // label font size: its height above the baseline              // beyond this many UAVs markers are written as pixels (one putImageData)

  const canvas = document.getElementById("map");
  const ctx = canvas.getContext("2d");
  const dots = document.getElementById("dots");
  const dctx = dots.getContext("2d");
  let image = null, pixels = null, dotsUsed = false;
  let dirty = true;
  const invalidate = () => { dirty = true; };
  const $ = (id) => document.getElementById(id);

  let scene = { bounds: null, objects: [], stations: [], sites: [], uavs: { ids: [], names: [], sensing_m: [], tx_m: [] },
                states: ["landed", "flying", "collided", "lost", "emergency", "awaiting"],
                colours: ["#8c8c8c", "#1f78f2", "#e61a1a", "#ff8c00", "#ffd900"] };
  let uavIndex = new Map();       // id -> index in scene.uavs
  let siteIndex = new Map();      // id -> site
  const buffer = [];              // {wall, f}
  let bufferBytes = 0;
  let shown = null;               // the frame on screen
  let paused = false, live = true, speed = 1, headWall = 0, lastTick = 0;
  let selected = null, detail = null;
  let replay = null;              // {paused, speed, t} while watching a `utsim replay`: the controls steer it
  let drawn = 0, labels = 0, ended = null;
  const labelBoxes = [];          // {x, y, w, h} of each label drawn, in CSS pixels
  let rowOf = new Map(), rowIds = null;
  const trails = new Map();       // id -> {pts: Float32Array(2*TRAIL_POINTS), len, lastT}
  let view = { bounds: null, zoom: 1, panX: 0, panY: 0 };
  let scale = 1, originX = 0, originY = 0;
  const eventLog = [];

  function parseFrame(buf) {
    const dv = new DataView(buf);
    const magic = String.fromCharCode(dv.getUint8(0), dv.getUint8(1), dv.getUint8(2), dv.getUint8(3));
    if (magic !== "UTV1") throw new Error("not a view frame");
    const n = dv.getUint32(4, true), a = dv.getUint32(40, true);
    let off = HEADER_BYTES;
    const take = (Type, count) => { const v = new Type(buf, off, count); off += v.byteLength; return v; };
    const f = {
      n, t: Number(dv.getBigUint64(8, true)) / 1e9, tick: Number(dv.getBigUint64(16, true)),
      rtf: dv.getFloat32(24, true), airborne: dv.getUint32(28, true), collided: dv.getUint32(32, true),
      rate: dv.getFloat32(36, true), ended: (dv.getUint32(44, true) & 1) !== 0,
    };
    f.ids = take(Uint32Array, n); f.x = take(Float32Array, n); f.y = take(Float32Array, n);
    f.heading = take(Float32Array, n); f.arcs = take(Uint32Array, 2 * a); f.state = take(Uint8Array, n);
    f.bytes = buf.byteLength;
    return f;
  }

  // --- connection -------------------------------------------------------------------------------
  function connect() {
    const ws = new WebSocket((location.protocol === "https:" ? "wss://" : "ws://") + location.host + "/ws");
    ws.binaryType = "arraybuffer";
    ws.onopen = () => { $("status").textContent = "connected"; if (selected !== null) select(selected, ws); };
    ws.onclose = () => { $("status").textContent = ended ? "run ended" : "disconnected, retrying…"; setTimeout(connect, 1000); };
    ws.onmessage = (ev) => {
      if (typeof ev.data === "string") { invalidate(); return onText(JSON.parse(ev.data)); }
      onFrame(parseFrame(ev.data));
    };
    api.socket = ws;
  }

  function onText(msg) {
    if (msg.type === "scene") setScene(msg);
    else if (msg.type === "detail") { if (msg.id === selected) { detail = msg; renderPanel(); } }
    else if (msg.type === "events") addEvents(msg.events);
    else if (msg.type === "restart") { eventLog.length = 0; addEvents([]); ended = null; }
    else if (msg.type === "end") { ended = msg; $("status").textContent = `run ended (${msg.reason}) at t = ${msg.t.toFixed(1)} s`; }
    else if (msg.type === "replay") onReplay(msg);
  }

  // --- steering a replay -------------------------------------------------------------------------
  function onReplay(msg) {
    const first = replay === null;
    replay = msg;
    if (first) { paused = false; live = true; }   // the page shows the replay as it comes
    $("pause").textContent = msg.paused ? "Resume" : "Pause";
    const choice = $("speed").querySelector(`option[value="${msg.speed}"]`);
    if (choice) $("speed").value = String(msg.speed);
    $("status").textContent = `replay ${msg.paused ? "paused" : "playing"} ×${msg.speed} at t = ${msg.t.toFixed(1)} s`;
  }
  function steer(pausedWanted, speedWanted) {
    if (api.socket && api.socket.readyState === WebSocket.OPEN)
      api.socket.send(JSON.stringify({ op: "control", paused: pausedWanted, speed: speedWanted }));
  }

  function setScene(s) {
    scene = Object.assign(scene, s);
    uavIndex = new Map(scene.uavs.ids.map((id, i) => [id, i]));
    siteIndex = new Map(scene.sites.map((site) => [site.id, site]));
    view.bounds = scene.bounds ? scene.bounds.slice() : null;
    $("title").textContent = "UTSim " + (scene.name || "") + (scene.run_id ? " · " + scene.run_id : "");
    invalidate();
    $("legend").innerHTML = "<h2>States</h2>" + scene.states.map((name, i) =>
      `<span><i class="swatch" style="background:${scene.colours[i]}"></i>${name}</span>`).join("");
  }

  function onFrame(f) {
    const now = performance.now();
    if (buffer.length && f.tick < buffer[buffer.length - 1].f.tick) {  // a replay started again
      buffer.length = 0; bufferBytes = 0; trails.clear(); headWall = now;
    }
    received++;
    buffer.push({ wall: now, f });
    bufferBytes += f.bytes;
    while (bufferBytes > BUFFER_BYTES && buffer.length > 1) bufferBytes -= buffer.shift().f.bytes;
    remember(f);
    growBounds(f);
  }

  function remember(f) {
    const wanted = f.n <= MAX_TRAILED;
    for (let i = 0; i < f.n; i++) {
      const id = f.ids[i];
      if (!wanted && id !== selected) continue;
      let tr = trails.get(id);
      if (!tr) { tr = { pts: new Float32Array(2 * TRAIL_POINTS), len: 0, lastT: -1e9 }; trails.set(id, tr); }
      if (f.t - tr.lastT < TRAIL_PERIOD_S) continue;
      tr.lastT = f.t;
      if (tr.len === TRAIL_POINTS) { tr.pts.copyWithin(0, 2); tr.len--; }
      tr.pts[2 * tr.len] = f.x[i]; tr.pts[2 * tr.len + 1] = f.y[i]; tr.len++;
    }
  }

  function growBounds(f) {
    if (!f.n) return;
    let x0 = Infinity, y0 = Infinity, x1 = -Infinity, y1 = -Infinity;
    for (let i = 0; i < f.n; i++) {
      const x = f.x[i], y = f.y[i];
      if (x < x0) x0 = x; if (x > x1) x1 = x; if (y < y0) y0 = y; if (y > y1) y1 = y;
    }
    const b = view.bounds;
    view.bounds = b ? [Math.min(b[0], x0), Math.min(b[1], y0), Math.max(b[2], x1), Math.max(b[3], y1)] : [x0, y0, x1, y1];
  }

  // --- playback ----------------------------------------------------------------------------------
  function pick(now) {
    if (!buffer.length) return null;
    if (paused) return shown;
    if (live && speed >= 1) { headWall = now; return buffer[buffer.length - 1].f; }
    headWall += (now - (pick.prev || now)) * speed;
    pick.prev = now;
    const newest = buffer[buffer.length - 1];
    if (headWall >= newest.wall) { headWall = newest.wall; if (speed >= 1) live = true; return newest.f; }
    if (headWall < buffer[0].wall) headWall = buffer[0].wall;
    let lo = 0, hi = buffer.length - 1;               // last frame that arrived before headWall
    while (lo < hi) { const mid = (lo + hi + 1) >> 1; if (buffer[mid].wall <= headWall) lo = mid; else hi = mid - 1; }
    return buffer[lo].f;
  }

  function setPaused(p) {
    paused = p;
    $("pause").textContent = p ? "Resume" : "Pause";
    if (!p) { live = false; headWall = buffer.length && shown ? wallOf(shown) : performance.now(); pick.prev = performance.now(); }
  }
  function wallOf(f) { for (let i = buffer.length - 1; i >= 0; i--) if (buffer[i].f === f) return buffer[i].wall; return performance.now(); }

  // --- drawing -----------------------------------------------------------------------------------
  function fit() {
    const w = canvas.clientWidth, h = canvas.clientHeight, dpr = window.devicePixelRatio || 1;
    let resized = false;
    if (canvas.width !== Math.round(w * dpr) || canvas.height !== Math.round(h * dpr)) {
      canvas.width = Math.round(w * dpr); canvas.height = Math.round(h * dpr);
      resized = true;
    }
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    const b = view.bounds || [-50, -50, 50, 50];
    const bw = Math.max(b[2] - b[0], 20), bh = Math.max(b[3] - b[1], 20), margin = 30;
    const base = Math.min((w - 2 * margin) / bw, (h - 2 * margin) / bh);
    scale = base * view.zoom;
    originX = w / 2 - ((b[0] + b[2]) / 2) * scale + view.panX;
    originY = h / 2 + ((b[1] + b[3]) / 2) * scale + view.panY;
    return resized;
  }
  const sx = (x) => originX + x * scale;
  const sy = (y) => originY - y * scale;

  let received = 0, drawMs = 0;
  function draw() {
    const now = performance.now();
    const f = pick(now);
    const resized = fit();
    if (f === shown && !dirty && !resized) { requestAnimationFrame(draw); return; }
    shown = f;
    dirty = false;
    const w = canvas.clientWidth, h = canvas.clientHeight;
    ctx.clearRect(0, 0, w, h);
    drawGrid(w, h);
    drawScene();
    drawn = 0;
    if (f) {
      ensureRows(f);
      if ($("trails").checked) drawTrails(f);
      if ($("arcs").checked) drawArcs(f);
      drawSelection(f);
      drawMarkers(f, w, h);
      updateCounters(f);
    }
    drawMs = 0.8 * drawMs + 0.2 * (performance.now() - now);
    requestAnimationFrame(draw);
  }

  function drawGrid(w, h) {
    const step = Math.pow(10, Math.ceil(Math.log10(60 / scale)));
    ctx.strokeStyle = "#e6e3dc"; ctx.lineWidth = 1; ctx.beginPath();
    const x0 = Math.floor(-originX / scale / step) * step, y0 = Math.floor((originY - h) / scale / step) * step;
    for (let x = x0; sx(x) < w; x += step) { ctx.moveTo(sx(x), 0); ctx.lineTo(sx(x), h); }
    for (let y = y0; sy(y) > 0; y += step) { ctx.moveTo(0, sy(y)); ctx.lineTo(w, sy(y)); }
    ctx.stroke();
    ctx.fillStyle = "#777"; ctx.font = "11px system-ui";
    ctx.fillText(`grid ${step} m`, 8, h - 8);
  }

  const ZONE_COLOURS = { "no-fly": "220,40,40", "restricted": "230,130,20", "keep-in": "40,150,60" };

  function zoneActive(z, t) {
    return (z.from_s === null || t >= z.from_s) && (z.until_s === null || t < z.until_s);
  }

  let zonesDrawn = { active: 0, inactive: 0, corridors: 0 };
  function drawAirspace() {
    const t = shown ? shown.t : 0;
    zonesDrawn = { active: 0, inactive: 0, corridors: (scene.corridors || []).length };
    for (const c of scene.corridors || []) {
      ctx.strokeStyle = "rgba(120,120,120,0.25)"; ctx.lineWidth = Math.max(2, c.width_m * scale); ctx.lineCap = "butt";
      ctx.beginPath(); c.points.forEach(([x, y], i) => (i ? ctx.lineTo(sx(x), sy(y)) : ctx.moveTo(sx(x), sy(y))));
      ctx.stroke(); ctx.lineWidth = 1;
    }
    for (const z of scene.zones || []) {
      const rgb = ZONE_COLOURS[z.kind] || "120,120,120", on = zoneActive(z, t);
      zonesDrawn[on ? "active" : "inactive"] += 1;
      ctx.fillStyle = `rgba(${rgb},${on && z.kind !== "keep-in" ? 0.15 : 0})`;
      ctx.strokeStyle = `rgba(${rgb},${on ? 0.9 : 0.3})`;
      ctx.setLineDash(on ? (z.kind === "keep-in" ? [6, 4] : []) : [2, 4]);
      ctx.beginPath();
      if (z.centre) ctx.arc(sx(z.centre[0]), sy(z.centre[1]), z.radius_m * scale, 0, 2 * Math.PI);
      else { z.polygon.forEach(([x, y], i) => (i ? ctx.lineTo(sx(x), sy(y)) : ctx.moveTo(sx(x), sy(y)))); ctx.closePath(); }
      ctx.fill(); ctx.stroke(); ctx.setLineDash([]);
      const [lx, ly] = z.centre || z.polygon[0];
      ctx.fillStyle = `rgb(${rgb})`; ctx.font = "11px system-ui";
      ctx.fillText(`${z.name} (${z.kind}${on ? "" : ", inactive"})`, sx(lx) + 4, sy(ly) - 4);
    }
  }

  function drawScene() {
    drawAirspace();
    for (const o of scene.objects) {
      ctx.fillStyle = "rgba(158,153,143,0.85)"; ctx.strokeStyle = "#6d6a63";
      ctx.beginPath();
      if (o.shape === "Cube") {
        const c = Math.cos(o.yaw), s = Math.sin(o.yaw);
        [[-1, -1], [1, -1], [1, 1], [-1, 1]].forEach(([u, v], i) => {
          const x = o.x + u * o.hx * c - v * o.hy * s, y = o.y + u * o.hx * s + v * o.hy * c;
          i ? ctx.lineTo(sx(x), sy(y)) : ctx.moveTo(sx(x), sy(y));
        });
        ctx.closePath();
      } else {
        ctx.arc(sx(o.x), sy(o.y), Math.max(2, o.hx * scale), 0, 2 * Math.PI);
      }
      ctx.fill(); ctx.stroke();
      if (o.path && o.path.length > 1) {
        ctx.setLineDash([4, 4]); ctx.beginPath();
        o.path.forEach(([x, y], i) => (i ? ctx.lineTo(sx(x), sy(y)) : ctx.moveTo(sx(x), sy(y))));
        ctx.closePath(); ctx.stroke(); ctx.setLineDash([]);
      }
      if (scale > 1.5) { ctx.fillStyle = "#444"; ctx.font = "11px system-ui"; ctx.fillText(o.name, sx(o.x) + 4, sy(o.y) - 4); }
    }
    for (const st of scene.stations) {
      ctx.fillStyle = "#26b34d"; ctx.fillRect(sx(st.x) - 5, sy(st.y) - 5, 10, 10);
      ctx.fillStyle = "#1b5e20"; ctx.font = "11px system-ui"; ctx.fillText(st.name, sx(st.x) + 7, sy(st.y) + 4);
    }
    for (const site of scene.sites) {
      ctx.strokeStyle = "rgba(123,31,162,0.35)"; ctx.setLineDash([2, 6]);
      ctx.beginPath(); ctx.arc(sx(site.x), sy(site.y), site.range_m * scale, 0, 2 * Math.PI); ctx.stroke(); ctx.setLineDash([]);
      ctx.fillStyle = "#7b1fa2"; ctx.beginPath(); ctx.moveTo(sx(site.x), sy(site.y) - 7);
      ctx.lineTo(sx(site.x) + 6, sy(site.y) + 5); ctx.lineTo(sx(site.x) - 6, sy(site.y) + 5); ctx.fill();
      ctx.fillText(site.name, sx(site.x) + 8, sy(site.y));
    }
  }

  function ensureRows(f) {
    if (rowIds === f.ids) return;
    let same = rowIds && rowIds.length === f.ids.length;
    for (let i = 0; same && i < f.n; i++) if (rowIds[i] !== f.ids[i]) same = false;
    rowIds = f.ids;
    if (same) return;
    rowOf = new Map();
    for (let i = 0; i < f.n; i++) rowOf.set(f.ids[i], i);
  }

  function positionOf(f, id) {
    const row = rowOf.get(id);
    if (row !== undefined) return [f.x[row], f.y[row]];
    const site = siteIndex.get(id);
    return site ? [site.x, site.y] : null;
  }

  function drawTrails(f) {
    ctx.lineWidth = 1.2;
    for (const [id, tr] of trails) {
      if (tr.len < 1 || (f.n > MAX_TRAILED && id !== selected)) continue;
      const row = rowOf.get(id);
      ctx.strokeStyle = row !== undefined ? scene.colours[f.state[row]] + "80" : "#99999980";
      ctx.beginPath();
      for (let k = 0; k < tr.len; k++) (k ? ctx.lineTo : ctx.moveTo).call(ctx, sx(tr.pts[2 * k]), sy(tr.pts[2 * k + 1]));
      if (row !== undefined) ctx.lineTo(sx(f.x[row]), sy(f.y[row]));
      ctx.stroke();
    }
  }

  function drawArcs(f) {
    const a = f.arcs.length / 2;
    if (!a) return;
    ctx.strokeStyle = "rgba(0,150,136,0.45)"; ctx.lineWidth = 1; ctx.beginPath();
    for (let k = 0; k < a; k++) {
      const p = positionOf(f, f.arcs[2 * k]), q = positionOf(f, f.arcs[2 * k + 1]);
      if (!p || !q) continue;
      const x0 = sx(p[0]), y0 = sy(p[1]), x1 = sx(q[0]), y1 = sy(q[1]);
      const mx = (x0 + x1) / 2 - (y1 - y0) * 0.15, my = (y0 + y1) / 2 + (x1 - x0) * 0.15;
      ctx.moveTo(x0, y0); ctx.quadraticCurveTo(mx, my, x1, y1);
    }
    ctx.stroke();
  }

  function drawSelection(f) {
    if (selected === null) return;
    const row = rowOf.get(selected);
    if (row === undefined) return;
    const x = sx(f.x[row]), y = sy(f.y[row]);
    const i = uavIndex.get(selected);
    if (i !== undefined) {
      ctx.lineWidth = 1.5;
      ctx.strokeStyle = "rgba(230,81,0,0.8)"; ctx.setLineDash([6, 4]);
      ctx.beginPath(); ctx.arc(x, y, scene.uavs.sensing_m[i] * scale, 0, 2 * Math.PI); ctx.stroke();
      ctx.strokeStyle = "rgba(0,137,123,0.8)"; ctx.setLineDash([2, 4]);
      ctx.beginPath(); ctx.arc(x, y, scene.uavs.tx_m[i] * scale, 0, 2 * Math.PI); ctx.stroke();
      ctx.setLineDash([]);
    }
    ctx.strokeStyle = "#000"; ctx.lineWidth = 2;
    ctx.beginPath(); ctx.arc(x, y, 11, 0, 2 * Math.PI); ctx.stroke();
  }

  function hexToPixel(hex) {   // "#rrggbb" -> RGBA bytes as one little-endian uint32
    const v = parseInt(hex.slice(1), 16);
    return (0xff000000 | ((v & 0xff) << 16) | (v & 0xff00) | ((v >> 16) & 0xff)) >>> 0;
  }

  function drawPixels(f) {
    const W = canvas.width, H = canvas.height, dpr = window.devicePixelRatio || 1;
    if (dots.width !== W || dots.height !== H || !image) {
      dots.width = W; dots.height = H;
      image = dctx.createImageData(W, H);
      pixels = new Uint32Array(image.data.buffer);
    }
    pixels.fill(0);
    const colours = scene.colours.map(hexToPixel);
    let count = 0;
    for (let i = 0; i < f.n; i++) {
      const x = Math.round((originX + f.x[i] * scale) * dpr), y = Math.round((originY - f.y[i] * scale) * dpr);
      if (!(x >= 0 && x < W && y >= 0 && y < H)) continue;
      count++;
      const c = colours[f.state[i]];
      if (x >= 1 && x < W - 1 && y >= 1 && y < H - 1) {
        const o = y * W + x;
        pixels[o - W - 1] = pixels[o - W] = pixels[o - W + 1] = c;
        pixels[o - 1] = pixels[o] = pixels[o + 1] = c;
        pixels[o + W - 1] = pixels[o + W] = pixels[o + W + 1] = c;
      } else pixels[y * W + x] = c;
      const hx = Math.cos(f.heading[i]), hy = -Math.sin(f.heading[i]);   // a short tick for the heading
      for (let k = 2; k <= 4; k++) {
        const px = x + Math.round(hx * k), py = y + Math.round(hy * k);
        if (px >= 0 && px < W && py >= 0 && py < H) pixels[py * W + px] = c;
      }
    }
    dctx.putImageData(image, 0, 0);
    dotsUsed = true;
    return count;
  }

  function drawMarkers(f, w, h) {
    if (f.n > PIXEL_MARKERS) { drawn = drawPixels(f); return; }
    if (dotsUsed) { dctx.clearRect(0, 0, dots.width, dots.height); dotsUsed = false; }
    const size = f.n > 300 ? 5 : 8;
    let count = 0;
    for (let s = 0; s < scene.colours.length; s++) {
      ctx.fillStyle = scene.colours[s];
      ctx.beginPath();
      for (let i = 0; i < f.n; i++) {
        if (f.state[i] !== s) continue;
        const x = sx(f.x[i]), y = sy(f.y[i]);
        if (!(x > -size && x < w + size && y > -size && y < h + size)) continue;
        const c = Math.cos(f.heading[i]), d = -Math.sin(f.heading[i]);   // screen y points down
        ctx.moveTo(x + c * size * 1.4, y + d * size * 1.4);
        ctx.lineTo(x - c * size * 0.8 - d * size * 0.8, y - d * size * 0.8 + c * size * 0.8);
        ctx.lineTo(x - c * size * 0.8 + d * size * 0.8, y - d * size * 0.8 - c * size * 0.8);
        ctx.closePath();
        count++;
      }
      ctx.fill();
    }
    drawn = count;
    labels = 0;
    labelBoxes.length = 0;
    if (f.n <= 60 && scale > 0.5) {
      ctx.fillStyle = "#222"; ctx.font = "11px system-ui"; ctx.textBaseline = "alphabetic";
      const taken = new Set();  // 80 x 14 px cells already labelled: a label never covers another
      for (let i = 0; i < f.n; i++) {
        const mx = sx(f.x[i]), my = sy(f.y[i]);
        if (!(mx > -size && mx < w + size && my > -size && my < h + size)) continue;
        const name = nameOf(f.ids[i]), width = ctx.measureText(name).width;
        // right of and above the marker, or on whichever side keeps the label on the map
        const x = mx + size + 3 + width <= w ? mx + size + 3 : mx - size - 3 - width;
        const y = my - size - LABEL_PX >= 0 ? my - size : my + size + LABEL_PX;
        const cell = `${Math.floor(x / 80)},${Math.floor(y / 14)}`;
        if (taken.has(cell)) continue;
        taken.add(cell);
        ctx.fillText(name, x, y);
        labelBoxes.push({ x, y: y - LABEL_PX, w: width, h: LABEL_PX });
        labels++;
      }
    }
  }

  function nameOf(id) {
    const i = uavIndex.get(id);
    if (i !== undefined) return scene.uavs.names[i];
    const site = siteIndex.get(id);  // a ground station or satellite: they send and receive too
    return site ? site.name : "uav" + id;
  }

  function updateCounters(f) {
    $("simtime").textContent = f.t.toFixed(2);
    $("rtf").textContent = f.rtf > 0 ? f.rtf.toFixed(f.rtf < 10 ? 2 : 0) : "–";
    $("airborne").textContent = f.airborne;
    $("collisions").textContent = f.collided;
    $("rate").textContent = f.rate.toFixed(0);
    if (replay) return;  // the replay's own state is on the status line
    if (!paused && !ended) $("status").textContent = live ? "live" : `playing ${speed}× (behind live)`;
    else if (paused) $("status").textContent = "paused";
  }

  // --- interaction -------------------------------------------------------------------------------
  function hit(px, py) {
    const f = shown;
    if (!f) return null;
    let best = null, bestD = HIT_PX * HIT_PX;
    for (let i = 0; i < f.n; i++) {
      const dx = sx(f.x[i]) - px, dy = sy(f.y[i]) - py, d = dx * dx + dy * dy;
      if (d <= bestD) { bestD = d; best = f.ids[i]; }
    }
    return best;
  }

  function select(id, ws) {
    selected = id; detail = null;
    invalidate();
    const sock = ws || api.socket;
    if (sock && sock.readyState === WebSocket.OPEN) sock.send(JSON.stringify({ op: "select", id }));
    renderPanel();
  }

  function esc(text) { return String(text).replace(/[&<>"]/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;" }[c])); }

  function renderPanel() {
    const panel = $("panel");
    if (selected === null) { panel.innerHTML = '<h2>UAV</h2><p class="hint">Click a UAV on the map.</p>'; return; }
    const f = shown, row = f ? rowOf.get(selected) : undefined;
    const state = row !== undefined ? scene.states[f.state[row]] : (detail ? detail.state : "?");
    const i = uavIndex.get(selected);
    let html = `<h2>UAV</h2><table>
      <tr><td>name</td><td id="panel-name">${esc(nameOf(selected))}</td></tr>
      <tr><td>id</td><td id="panel-id">${selected}</td></tr>
      <tr><td>state</td><td id="panel-state" class="state" style="color:${row !== undefined ? scene.colours[f.state[row]] : "#000"}">${esc(state)}</td></tr>`;
    if (i !== undefined) html += `<tr><td>ranges</td><td>sensing ${scene.uavs.sensing_m[i]} m, tx ${scene.uavs.tx_m[i]} m</td></tr>`;
    if (detail) {
      html += `<tr><td>type</td><td>${esc(detail.uav_type)}</td></tr>
        <tr><td>position</td><td>${detail.position_m.map((v) => v.toFixed(1)).join(", ")} m</td></tr>
        <tr><td>speed</td><td>${detail.speed_mps.toFixed(1)} m/s (climb ${detail.climb_mps.toFixed(1)})</td></tr>
        <tr><td>battery</td><td>${(detail.battery * 100).toFixed(1)} %</td></tr>
        <tr><td>flags</td><td>${esc(detail.flags.join(" "))}</td></tr></table>
        <h2>Last messages</h2><ol>${detail.messages.map((m) => `<li>t=${m.t.toFixed(1)} ${m.dir} ${esc(m.kind)} ${m.dir === "sent" ? "to" : "from"} ${esc(m.other_name ?? nameOf(m.other))}</li>`).join("") || "<li>none yet</li>"}</ol>
        <h2>Event log</h2><ol id="panel-events">${detail.events.map((e) => `<li>t=${e.t.toFixed(1)} ${esc(e.kind)} ${esc(e.other)} ${esc(e.detail)}</li>`).join("") || "<li>none yet</li>"}</ol>`;
    } else html += "</table>";
    panel.innerHTML = html;
  }

  function addEvents(events) {
    for (const e of events) eventLog.push(e);
    while (eventLog.length > 200) eventLog.shift();
    $("log").innerHTML = eventLog.slice(-60).reverse().map((e) =>
      `<li>t=${e.t.toFixed(1)} ${esc(e.name || "")} ${esc(e.kind)} ${esc(e.other)}</li>`).join("");
  }

  let drag = null;
  canvas.addEventListener("mousedown", (ev) => { drag = { x: ev.clientX, y: ev.clientY, moved: false }; });
  window.addEventListener("mousemove", (ev) => {
    if (!drag) return;
    const dx = ev.clientX - drag.x, dy = ev.clientY - drag.y;
    if (drag.moved || Math.abs(dx) + Math.abs(dy) > 4) {
      drag.moved = true; view.panX += dx; view.panY += dy; drag.x = ev.clientX; drag.y = ev.clientY;
      invalidate();
    }
  });
  window.addEventListener("mouseup", (ev) => {
    if (drag && !drag.moved && ev.target === canvas) {
      const r = canvas.getBoundingClientRect();
      const id = hit(ev.clientX - r.left, ev.clientY - r.top);
      if (id !== null) select(id);
    }
    drag = null;
  });
  canvas.addEventListener("wheel", (ev) => {
    ev.preventDefault();
    const r = canvas.getBoundingClientRect(), px = ev.clientX - r.left, py = ev.clientY - r.top;
    const k = Math.exp(-ev.deltaY * 0.001);
    // keep the world point under the cursor fixed
    const wx = (px - originX) / scale, wy = (originY - py) / scale;
    view.zoom *= k; fit();
    view.panX += px - sx(wx); view.panY += py - sy(wy);
    invalidate();
  }, { passive: false });
  canvas.addEventListener("dblclick", () => { view.zoom = 1; view.panX = 0; view.panY = 0; invalidate(); });
  $("trails").addEventListener("change", invalidate);
  $("arcs").addEventListener("change", invalidate);
  $("pause").addEventListener("click", () => (replay ? steer(!replay.paused, 0) : setPaused(!paused)));
  $("live").addEventListener("click", () => { paused = false; live = true; $("pause").textContent = "Pause"; });
  $("speed").addEventListener("change", (ev) => {
    if (replay) return steer(replay.paused, parseFloat(ev.target.value));
    speed = parseFloat(ev.target.value);
    if (speed < 1 && live) { live = false; headWall = performance.now(); pick.prev = performance.now(); }
  });
  window.addEventListener("keydown", (ev) => {
    if (ev.key === " " && ev.target === document.body) { ev.preventDefault(); replay ? steer(!replay.paused, 0) : setPaused(!paused); }
  });

  // --- what tests and users can ask the page -----------------------------------------------------
  const api = {
    socket: null,
    drawnMarkers: () => drawn,
    drawnZones: () => zonesDrawn,
    drawnLabels: () => labels,
    labelBoxes: () => labelBoxes.slice(),
    size: () => ({ w: canvas.clientWidth, h: canvas.clientHeight }),
    lastFrame: () => shown && { n: shown.n, airborne: shown.airborne, collided: shown.collided, tick: shown.tick, t: shown.t,
                                ids: Array.from(shown.ids), states: Array.from(shown.state, (s) => scene.states[s]) },
    received: () => received,
    drawMs: () => drawMs,
    markerAt: (id) => { const f = shown; if (!f) return null; const row = rowOf.get(id); return row === undefined ? null : { x: sx(f.x[row]), y: sy(f.y[row]) }; },
    selected: () => selected,
    paused: () => paused,
    scene: () => scene,
    pause: () => setPaused(true),
    resume: () => setPaused(false),
    replay: () => replay,
    steer: (p, s) => steer(p, s || 0),
  };
  window.utsimView = api;
  setInterval(() => { if (selected !== null && !detail) renderPanel(); }, 500);
  connect();
  requestAnimationFrame(draw);
})();
