// The operator's page of dishmotiond (docs/service.md, "The operator's page"): a client of the service's own
// API (/api/v1/…) and stream (/api/v1/stream), as any other. It holds no model: every figure it shows comes
// from the service (positions, limits, the pose, the reachable sky); it only formats and draws them.
//
// Security: every value is set with textContent or an SVG attribute, never parsed as HTML; the token is asked
// for when a command first needs it and kept in this closure only (never in storage, never in the URL);
// the service's Content-Security-Policy allows this file and uPlot's, nothing inline.
"use strict";

(() => {
  // ---- small helpers ------------------------------------------------------------------------------------
  const $ = (id) => document.getElementById(id);
  const SVG = "http://www.w3.org/2000/svg";
  function el(tag, cls, text) {
    const e = document.createElement(tag);
    if (cls) e.className = cls;
    if (text !== undefined && text !== null) e.textContent = String(text);
    return e;
  }
  function svg(tag, attrs, text) {
    const e = document.createElementNS(SVG, tag);
    for (const [k, v] of Object.entries(attrs || {})) e.setAttribute(k, String(v));
    if (text !== undefined) e.textContent = String(text);
    return e;
  }
  const finite = (v) => typeof v === "number" && Number.isFinite(v);
  const fixed = (v, d) => (finite(v) ? v.toFixed(d) : "—");
  const utc = (t) => (finite(t) ? new Date(t * 1000).toISOString().replace("T", " ").slice(0, 21) + " UTC" : "—");
  const clamp01 = (x) => Math.min(1, Math.max(0, x));
  const COLORS = ["#58a6ff", "#3fb950", "#e3b341", "#f778ba", "#a371f7", "#ff7b72", "#39c5cf", "#d2a8ff",
                  "#ffa657", "#7ee787", "#79c0ff", "#f2cc60", "#ff9bce", "#b4a7ff", "#56d4dd", "#ffb77c"];

  // The displayed precision, shared by the table and the tests that read it back.
  const DIGITS = { position: 3, error: 4, speed: 3, current: 2, temperature: 1, angle: 4 };
  const LIVE_WINDOW_S = 300;  // the live plots' span
  const MAX_EVENTS = 200;     // events kept on the page
  const MAX_ANSWERS = 50;     // command answers kept on the page

  // ---- the token: in memory only ---------------------------------------------------------------------------
  let token = null;
  let tokenAsk = null;  // the pending question, shared by the callers that need it at once
  function askToken(why) {
    if (tokenAsk) return tokenAsk;
    const dialog = $("token-dialog"), input = $("token-input");
    $("token-why").textContent = why || "";
    input.value = "";
    tokenAsk = new Promise((resolve) => {
      const done = (value) => {
        $("token-ok").onclick = $("token-cancel").onclick = input.onkeydown = dialog.oncancel = null;
        input.value = "";
        if (dialog.open) dialog.close();
        tokenAsk = null;
        if (value) token = value;
        resolve(value || null);
      };
      $("token-ok").onclick = () => done(input.value.trim());
      $("token-cancel").onclick = () => done(null);
      dialog.oncancel = (e) => { e.preventDefault(); done(null); };
      input.onkeydown = (e) => { if (e.key === "Enter") done(input.value.trim()); };
      dialog.showModal();
      input.focus();
    });
    return tokenAsk;
  }
  const authHeaders = () => (token ? { Authorization: "Bearer " + token } : {});

  // ---- the API ---------------------------------------------------------------------------------------------
  async function get(path) {
    for (let attempt = 0; attempt < 2; ++attempt) {
      const r = await fetch(path, { headers: authHeaders(), cache: "no-store" });
      if (r.status === 401 && attempt === 0) {
        // Off loopback every request needs the token.
        token = null;
        if (await askToken("this service needs its token to be read")) continue;
      }
      const body = await r.json().catch(() => null);
      if (!r.ok) throw new Error(`${path}: HTTP ${r.status}${body && body.reason ? ": " + body.reason : ""}`);
      return body;
    }
    throw new Error(`${path}: no token`);
  }

  // Commands: each answer on the page, then its completion (from the stream's completion event, or the
  // command's record while the stream is down).
  const pendingCompletion = new Map();  // command id → its line on the page
  function answerLine(text) {
    const list = $("answers");
    const li = el("li", "sending", text);
    list.prepend(li);
    while (list.children.length > MAX_ANSWERS) list.lastChild.remove();
    return li;
  }
  function describeArgs(args) {
    const parts = Object.entries(args || {}).map(([k, v]) => `${k}=${typeof v === "object" ? JSON.stringify(v) : v}`);
    return parts.length ? " " + parts.join(" ") : "";
  }
  async function command(name, args) {
    const li = answerLine(`${name}${describeArgs(args)}: sending`);
    if (!token && !(await askToken(`'${name}' needs the service's token`))) {
      li.className = "error";
      li.textContent = `${name}: not sent (no token)`;
      return null;
    }
    let r, body;
    try {
      r = await fetch("/api/v1/commands", {
        method: "POST",
        headers: { "Content-Type": "application/json", ...authHeaders() },
        body: JSON.stringify({ command: name, args: args || {} }),
        cache: "no-store",
      });
      body = await r.json().catch(() => ({}));
    } catch (e) {
      li.className = "error";
      li.textContent = `${name}: not sent (${e.message})`;
      return null;
    }
    if (r.status === 401) {
      token = null;  // asked for again at the next command
      li.className = "error";
      li.textContent = `${name}: refused, the token is not valid (${body.reason || "401"})`;
      return null;
    }
    if (!r.ok) {
      li.className = "error";
      // A malformed request (400): the service says which argument and why.
      li.textContent = `${name}${describeArgs(args)}: refused (HTTP ${r.status}): ${body.code ? "[" + body.code + "] " : ""}${body.reason || ""}`;
      return null;
    }
    if (body.answer === "accepted") {
      li.className = "accepted";
      li.textContent = `#${body.id} ${name}${describeArgs(args)}: accepted, running`;
      li.dataset.id = body.id;
      pendingCompletion.set(body.id, li);
      setTimeout(() => pollCompletion(body.id), 1000);
    } else {
      li.className = "rejected";
      li.textContent = `#${body.id} ${name}${describeArgs(args)}: rejected [${body.code || "?"}]: ${body.reason}`;
    }
    return body;
  }
  function completed(id, completion, reason) {
    const li = pendingCompletion.get(id);
    if (!li) return;
    pendingCompletion.delete(id);
    li.className = completion;
    li.textContent = li.textContent.replace(/: accepted, running$/, `: ${completion}${reason ? " (" + reason + ")" : ""}`);
  }
  async function pollCompletion(id) {
    if (!pendingCompletion.has(id)) return;
    try {
      const c = await get(`/api/v1/commands/${id}`);
      if (c.completion) return completed(id, c.completion, c.completion_reason);
    } catch (e) { /* the service is away: the stream's reconnection says so */ }
    setTimeout(() => pollCompletion(id), streamUp ? 5000 : 1000);
  }

  // ---- state -----------------------------------------------------------------------------------------------
  let config = null, sky = null, status = null;
  let axisNames = [];
  const commandsSeen = new Map();  // id → its record (who sent the active command)

  // ---- the axes table: stroke bars and values --------------------------------------------------------------
  const rows = [];  // per axis: its cells and the bar's markers
  function buildAxes() {
    const body = $("axes-body");
    body.replaceChildren();
    rows.length = 0;
    for (const a of config.axes) {
      const tr = el("tr");
      tr.dataset.axis = a.name;
      tr.append(el("td", "name", a.name));
      const barCell = el("td", "bar-cell");
      const bar = el("div", "bar");
      // The bar spans the final limits with a margin; the stroke, the pre-limits and the final limits on it.
      const lo = Math.min(a.final_limit_mm[0], a.stroke_mm[0]), hi = Math.max(a.final_limit_mm[1], a.stroke_mm[1]);
      const margin = 0.04 * (hi - lo);
      const span = [lo - margin, hi + margin];
      const x = (mm) => (100 * clamp01((mm - span[0]) / (span[1] - span[0]))).toFixed(2) + "%";
      const travel = el("div", "travel");
      travel.style.left = x(a.final_limit_mm[0]);
      travel.style.width = `calc(${x(a.final_limit_mm[1])} - ${x(a.final_limit_mm[0])})`;
      const stroke = el("div", "stroke");
      stroke.style.left = x(a.stroke_mm[0]);
      stroke.style.width = `calc(${x(a.stroke_mm[1])} - ${x(a.stroke_mm[0])})`;
      stroke.title = `stroke [${a.stroke_mm[0]}, ${a.stroke_mm[1]}] mm`;
      bar.append(travel, stroke);
      for (const [v, kind] of [[a.prelimit_mm[0], "pre"], [a.prelimit_mm[1], "pre"],
                               [a.final_limit_mm[0], "final"], [a.final_limit_mm[1], "final"]]) {
        const t = el("div", "tick " + kind);
        t.style.left = x(v);
        t.title = `${kind === "pre" ? "pre-limit" : "final limit"} at ${v.toFixed(3)} mm`;
        bar.append(t);
      }
      const demand = el("div", "mark demand", "▲"), actual = el("div", "mark actual", "●");
      bar.append(demand, actual);
      barCell.append(bar);
      tr.append(barCell);
      const cell = (cls) => { const td = el("td", cls); tr.append(td); return td; };
      const r = {
        name: a.name, x, demand, actual,
        demandCell: cell("demand"), actualCell: cell("actual"), errorCell: cell("error"),
        speedCell: cell("speed"), currentCell: cell("current"), temperatureCell: cell("temperature"),
        switchesCell: cell("switches"), driveCell: cell("drive"),
      };
      rows.push(r);
      body.append(tr);
    }
  }
  // One axis's values (from a stream sample or the status: the same keys).
  function showAxis(r, a) {
    r.demandCell.textContent = fixed(a.demand_mm, DIGITS.position);
    r.actualCell.textContent = fixed(a.actual_mm, DIGITS.position);
    r.errorCell.textContent = fixed(a.error_mm, DIGITS.error);
    r.errorCell.classList.toggle("error-high", finite(a.error_mm) && config &&
      Math.abs(a.error_mm) > 0.5 * config.following_error_limit_mm);
    r.speedCell.textContent = fixed(a.speed_mm_s, DIGITS.speed);
    r.currentCell.textContent = fixed(a.current_a, DIGITS.current);
    r.temperatureCell.textContent = fixed(a.winding_temperature_c, DIGITS.temperature);
    const sw = Array.isArray(a.limit_switches) ? a.limit_switches : [];
    r.switchesCell.textContent = sw.length ? sw.join(" ") : "—";
    r.switchesCell.classList.toggle("switch-on", sw.length > 0);
    if (a.drive_status !== undefined) {
      r.driveCell.textContent = a.drive_status;
      r.driveCell.className = "drive drive-" + a.drive_status;
    }
    if (finite(a.demand_mm)) r.demand.style.left = r.x(a.demand_mm);
    if (finite(a.actual_mm)) r.actual.style.left = r.x(a.actual_mm);
  }
  function showAxes(list) {
    if (!Array.isArray(list)) return;
    list.forEach((a, i) => { if (rows[i] && rows[i].name === a.name) showAxis(rows[i], a); });
  }

  // ---- the state header, faults, warnings ------------------------------------------------------------------
  function showState(s) {
    const summary = $("summary-state");
    summary.textContent = s.summary_state || "—";
    summary.className = "pill state-" + (s.summary_state || "none");
    const motion = $("motion-state");
    motion.textContent = s.motion_state || "—";
    motion.className = "pill motion-" + (s.motion_state || "none");
    if ("receiver" in s) $("receiver").textContent = s.receiver || "none";
    $("elevation").textContent = finite(s.elevation_deg) ? s.elevation_deg.toFixed(2) + "°" : "unknown";
    if ("elevation_tracking" in s) $("tracking").textContent = s.elevation_tracking ? "on" : "off";
    if (finite(s.time)) $("clock").textContent = utc(s.time);
  }
  let alarmsShown = "";
  function showAlarms(s) {
    // Rebuilt only when they change (the list stays put for a reader, a click or a test).
    const key = JSON.stringify([s.faults, s.fault_details, s.warnings, s.warning_details]);
    if (key === alarmsShown) return;
    alarmsShown = key;
    const list = (ul, details, names) => {
      ul.replaceChildren();
      const byName = new Map((details || []).map((d) => [d.name, d]));
      for (const n of names || []) {
        const d = byName.get(n) || { name: n };
        const li = el("li");
        li.dataset.name = n;
        if (d.axis) li.dataset.axis = d.axis;
        li.append(el("span", "alarm-name", n));
        if (d.axis) li.append(el("span", "alarm-axis", d.axis));
        if (d.text) li.append(el("span", "alarm-text", d.text));
        ul.append(li);
      }
    };
    list($("faults"), s.fault_details, s.faults);
    list($("warnings"), s.warning_details, s.warnings);
    $("no-alarms").hidden = (s.faults || []).length + (s.warnings || []).length > 0;
  }
  async function showControlSource(s) {
    const target = $("control-source");
    if (!s.active_command) { target.textContent = "idle"; return; }
    let c = commandsSeen.get(s.active_command);
    if (!c) {
      try { c = await get(`/api/v1/commands/${s.active_command}`); } catch (e) { return; }
      commandsSeen.set(s.active_command, c);
      if (commandsSeen.size > 100) commandsSeen.delete(commandsSeen.keys().next().value);
    }
    target.textContent = `#${c.id} ${c.command} from ${c.front} (${c.who})`;
  }

  // ---- the pose diagram ------------------------------------------------------------------------------------
  const diagram = { parts: null };
  function axisOf(name) { return config.axes.find((a) => a.name === name); }
  function buildDiagram() {
    const root = $("diagram");
    root.replaceChildren();
    if (config.kind === "xy") return buildSky(root);
    $("diagram-title").textContent = "Subreflector pose and primary-focus receivers";
    // Left: the mirror's vertex in x, y (mm; the circle is the rest position) with its tilt as an arrow;
    // beside it z. Right: the receivers' carriage in the YP–ZP plane, with each primary-focus receiver's
    // position and the park.
    const ax = axisOf("AX"), ay = axisOf("AY");
    const R = Math.max(ax ? Math.max(-ax.stroke_mm[0], ax.stroke_mm[1]) : 80, ay ? Math.max(-ay.stroke_mm[0], ay.stroke_mm[1]) : 80);
    const c = { x: 100, y: 110, r: 90 };
    root.append(svg("rect", { x: c.x - c.r, y: c.y - c.r, width: 2 * c.r, height: 2 * c.r, fill: "none", stroke: "#2c3640" }));
    root.append(svg("line", { x1: c.x - c.r, y1: c.y, x2: c.x + c.r, y2: c.y, stroke: "#2c3640" }));
    root.append(svg("line", { x1: c.x, y1: c.y - c.r, x2: c.x, y2: c.y + c.r, stroke: "#2c3640" }));
    root.append(svg("text", { x: c.x - c.r, y: c.y - c.r - 6 }, `mirror x, y (±${R} mm)`));
    root.append(svg("text", { x: c.x - c.r, y: c.y + c.r + 12 }, "tilt ×: 1° = half the box"));
    root.append(svg("text", { x: c.x + c.r - 10, y: c.y - 4 }, "x"));
    root.append(svg("text", { x: c.x + 4, y: c.y - c.r + 11 }, "y"));
    root.append(svg("circle", { cx: c.x, cy: c.y, r: 14, fill: "none", stroke: "#3a4754", "stroke-dasharray": "3 3" }));
    const mirror = svg("circle", { cx: c.x, cy: c.y, r: 14, fill: "rgba(88,166,255,.25)", stroke: "#58a6ff" });
    const tilt = svg("line", { x1: c.x, y1: c.y, x2: c.x, y2: c.y, stroke: "#e3b341", "stroke-width": 2 });
    root.append(mirror, tilt);
    // z: a vertical gauge within the Z actuators' stroke.
    const az = axisOf("AZ1");
    const zr = az ? az.stroke_mm : [-125, 125];
    const zg = { x: 205, top: 25, h: 170 };
    root.append(svg("rect", { x: zg.x, y: zg.top, width: 8, height: zg.h, fill: "#2d5b86" }));
    root.append(svg("text", { x: zg.x - 3, y: zg.top - 6 }, "z"));
    const zMark = svg("rect", { x: zg.x - 4, y: zg.top, width: 16, height: 3, fill: "#fff" });
    root.append(zMark);
    // The receivers' carriage.
    const yp = axisOf("YP"), zp = axisOf("ZP");
    let carriage = null, toBox = null;
    if (yp && zp) {
      const box = { x: 245, y: 20, w: 165, h: 175 };
      toBox = (ypmm, zpmm) => [box.x + box.w * clamp01((ypmm - yp.stroke_mm[0]) / (yp.stroke_mm[1] - yp.stroke_mm[0])),
                                box.y + box.h * (1 - clamp01((zpmm - zp.stroke_mm[0]) / (zp.stroke_mm[1] - zp.stroke_mm[0])))];
      root.append(svg("rect", { x: box.x, y: box.y, width: box.w, height: box.h, fill: "none", stroke: "#2c3640" }));
      root.append(svg("text", { x: box.x, y: box.y - 6 }, "receivers: YP →, ZP ↑"));
      for (const rcv of config.receivers) {
        if (rcv.focus !== "primary" || !rcv.positions_mm) continue;
        const [px, py] = toBox(rcv.positions_mm.YP ?? 0, rcv.positions_mm.ZP ?? 0);
        root.append(svg("rect", { x: px - 4, y: py - 4, width: 8, height: 8, fill: "none", stroke: "#3fb950" }));
        const right = px > box.x + box.w - 40;  // the label inside the box
        root.append(svg("text", { x: right ? px - 7 : px + 7, y: py + 4, "text-anchor": right ? "end" : "start" }, rcv.code));
      }
      const park = config.focus_change && config.focus_change.receiver_park_mm;
      if (park && finite(park.YP) && finite(park.ZP)) {
        const [px, py] = toBox(park.YP, park.ZP);
        root.append(svg("path", { d: `M${px - 5} ${py}L${px} ${py - 5}L${px + 5} ${py}L${px} ${py + 5}Z`, fill: "none", stroke: "#8a97a5" }));
        root.append(svg("text", { x: px - 7, y: py + 16, "text-anchor": "end" }, "park"));
      }
      carriage = svg("circle", { cx: box.x, cy: box.y, r: 5, fill: "#fff" });
      root.append(carriage);
    }
    diagram.parts = { c, R, mirror, tilt, zg, zr, zMark, carriage, toBox };
  }
  function buildSky(root) {
    $("diagram-title").textContent = "Direction on the sky (north up, east right)";
    const c = { x: 210, y: 110, r: 100 };
    const radius = (elDeg) => c.r * (1 - elDeg / 90);
    const point = (azDeg, elDeg) => {
      const a = (azDeg * Math.PI) / 180, r = radius(elDeg);
      return [c.x + r * Math.sin(a), c.y - r * Math.cos(a)];
    };
    root.append(svg("circle", { cx: c.x, cy: c.y, r: c.r, fill: "#0b1a2a", stroke: "#2c3640" }));
    if (sky) {
      // The directions the strokes cannot reach: one path of grid cells.
      let d = "";
      const da = sky.az_step_deg, de = sky.el_step_deg;
      for (let j = 0; j < sky.el_count; ++j) {
        for (let i = 0; i < sky.az_count; ++i) {
          if (sky.reachable[j * sky.az_count + i]) continue;
          const el0 = Math.max(0, sky.el_min_deg + (j - 0.5) * de), el1 = Math.min(90, sky.el_min_deg + (j + 0.5) * de);
          const a0 = (i - 0.5) * da, a1 = (i + 0.5) * da;
          const p = [point(a0, el0), point(a1, el0), point(a1, el1), point(a0, el1)];
          d += `M${p[0][0].toFixed(1)} ${p[0][1].toFixed(1)}` + p.slice(1).map((q) => `L${q[0].toFixed(1)} ${q[1].toFixed(1)}`).join("") + "Z";
        }
      }
      if (d) root.append(svg("path", { d, fill: "rgba(248,81,73,.35)", stroke: "none" }));
      root.append(svg("circle", { cx: c.x, cy: c.y, r: radius(sky.elevation_limit_deg), fill: "none", stroke: "#d29922", "stroke-dasharray": "4 3" }));
      for (const k of sky.keyholes) {
        const [kx, ky] = point(k.azimuth_deg, k.elevation_deg);
        const w = Math.max(4, (c.r * sky.keyhole_warning_deg) / 90);
        root.append(svg("circle", { cx: kx, cy: ky, r: w, fill: "none", stroke: "#f85149" }));
        root.append(svg("path", { d: `M${kx - 4} ${ky - 4}L${kx + 4} ${ky + 4}M${kx - 4} ${ky + 4}L${kx + 4} ${ky - 4}`, stroke: "#f85149", "stroke-width": 2 }));
      }
    }
    for (const e of [30, 60]) root.append(svg("circle", { cx: c.x, cy: c.y, r: radius(e), fill: "none", stroke: "#2c3640" }));
    for (const [label, az] of [["N", 0], ["E", 90], ["S", 180], ["W", 270]]) {
      const [x, y] = point(az, -8);
      root.append(svg("text", { x: x - 3, y: y + 4 }, label));
    }
    root.append(svg("text", { x: 4, y: 14 }, "red: out of the strokes"));
    root.append(svg("text", { x: 4, y: 28 }, "dashed: elevation limit"));
    root.append(svg("text", { x: 4, y: 42 }, "×: keyholes"));
    const demand = svg("circle", { cx: c.x, cy: c.y, r: 7, fill: "none", stroke: "#e3b341", "stroke-width": 2 });
    const actual = svg("circle", { cx: c.x, cy: c.y, r: 4, fill: "#fff" });
    root.append(demand, actual);
    diagram.parts = { sky: true, point, demand, actual };
  }
  function showPose(pose, reason) {
    const table = $("pose-values");
    table.replaceChildren();
    const p = diagram.parts;
    if (!pose) {
      table.append(kv("pose", reason || "unknown"));  // the service says why (status.pose_reason)
      return;
    }
    if (p && p.sky) {
      const [x, y] = p.point(pose.azimuth_deg, pose.elevation_deg);
      p.actual.setAttribute("cx", x.toFixed(1));
      p.actual.setAttribute("cy", y.toFixed(1));
      if (finite(pose.demand_azimuth_deg)) {
        const [dx, dy] = p.point(pose.demand_azimuth_deg, pose.demand_elevation_deg);
        p.demand.setAttribute("cx", dx.toFixed(1));
        p.demand.setAttribute("cy", dy.toFixed(1));
      }
      table.append(kv("azimuth", fixed(pose.azimuth_deg, DIGITS.angle) + "°"),
                   kv("elevation", fixed(pose.elevation_deg, DIGITS.angle) + "°"),
                   kv("demanded", `${fixed(pose.demand_azimuth_deg, DIGITS.angle)}°, ${fixed(pose.demand_elevation_deg, DIGITS.angle)}°`));
      return;
    }
    if (p) {
      const s = p.c.r / p.R;  // px per mm
      const mx = p.c.x + s * (pose.x_mm || 0), my = p.c.y - s * (pose.y_mm || 0);
      p.mirror.setAttribute("cx", mx.toFixed(1));
      p.mirror.setAttribute("cy", my.toFixed(1));
      // The tilt, exaggerated: 1° = the half-width of the box. θy tilts the mirror's axis towards +x, θx
      // towards −y (right-handed rotations about x and y).
      const k = p.c.r;
      p.tilt.setAttribute("x1", mx.toFixed(1));
      p.tilt.setAttribute("y1", my.toFixed(1));
      p.tilt.setAttribute("x2", (mx + k * (pose.theta_y_deg || 0)).toFixed(1));
      p.tilt.setAttribute("y2", (my + k * (pose.theta_x_deg || 0)).toFixed(1));
      const zf = clamp01(((pose.z_mm || 0) - p.zr[0]) / (p.zr[1] - p.zr[0]));
      p.zMark.setAttribute("y", (p.zg.top + p.zg.h * (1 - zf) - 1.5).toFixed(1));
    }
    table.append(kv("x", fixed(pose.x_mm, DIGITS.position) + " mm"), kv("y", fixed(pose.y_mm, DIGITS.position) + " mm"),
                 kv("z", fixed(pose.z_mm, DIGITS.position) + " mm"),
                 kv("θx", fixed(pose.theta_x_deg, DIGITS.angle) + "°"), kv("θy", fixed(pose.theta_y_deg, DIGITS.angle) + "°"));
  }
  function showCarriage(axes) {
    const p = diagram.parts;
    if (!p || !p.carriage || !Array.isArray(axes)) return;
    const yp = axes.find((a) => a.name === "YP"), zp = axes.find((a) => a.name === "ZP");
    if (!yp || !zp) return;
    const [x, y] = p.toBox(yp.actual_mm, zp.actual_mm);
    p.carriage.setAttribute("cx", x.toFixed(1));
    p.carriage.setAttribute("cy", y.toFixed(1));
  }
  function kv(k, v) {
    const tr = el("tr");
    tr.append(el("td", null, k), el("td", null, v));
    return tr;
  }

  // ---- plots -----------------------------------------------------------------------------------------------
  // A ring of the last samples, each value stored twice (at i and i + capacity) so that the window is always
  // one contiguous subarray: no copy and no allocation per sample, and the page does not grow.
  class Ring {
    constructor(capacity, series) {
      this.capacity = capacity;
      this.data = Array.from({ length: series + 1 }, () => new Float64Array(2 * capacity));
      this.head = 0;
      this.count = 0;
    }
    push(values) {
      const i = this.head, n = this.capacity;
      for (let k = 0; k < this.data.length; ++k) {
        const v = values[k];
        this.data[k][i] = v;
        this.data[k][i + n] = v;
      }
      this.head = (i + 1) % n;
      this.count = Math.min(this.count + 1, n);
    }
    clear() { this.head = 0; this.count = 0; }
    lastTime() { return this.count ? this.data[0][(this.head - 1 + this.capacity) % this.capacity] : -Infinity; }
    view() {
      const start = (this.head - this.count + this.capacity) % this.capacity;
      return this.data.map((d) => d.subarray(start, start + this.count));
    }
  }
  const PLOTS = [
    { key: "position", title: "actual positions", unit: "mm", value: (a) => a.actual_mm },
    { key: "error", title: "following errors", unit: "mm", value: (a) => a.error_mm },
    { key: "current", title: "motor currents", unit: "A", value: (a) => a.current_a },
    { key: "temperature", title: "winding temperatures", unit: "°C", value: (a) => a.winding_temperature_c },
  ];
  // drawMs: how long the last redraws' scripts took; canvasMs: each chart's canvas drawing (uPlot's drawClear
  // to draw hooks). Bounded lists, for bench/bench_page.py and a console.
  const live = { charts: {}, rings: {}, dirty: false, lastDraw: 0, samples: 0, drawMs: [], canvasMs: [] };
  const bounded = (list, v) => { list.push(v); if (list.length > 256) list.shift(); };
  const history = { charts: {} };
  function chartOptions(title, unit, width) {
    return {
      title, width, height: 210,
      tzDate: (ts) => uPlot.tzDate(new Date(ts * 1e3), "Etc/UTC"),
      scales: { x: { time: true } },
      cursor: { drag: { x: true, y: false } },
      hooks: {
        drawClear: [(u) => { u.drawStart = performance.now(); }],
        draw: [(u) => bounded(live.canvasMs, performance.now() - u.drawStart)],
      },
      legend: { live: true },
      series: [{ label: "time (UTC)", value: (u, v) => (v === null || v === undefined ? "—" : utc(v)) }, ...axisNames.map((n, i) => ({
        label: n, stroke: COLORS[i % COLORS.length], width: 1.25, points: { show: false },
        value: (u, v) => (v === null || v === undefined ? "—" : v.toFixed(unit === "°C" ? 2 : 4)),
      }))],
      axes: [
        { stroke: "#8a97a5", grid: { stroke: "#2c3640", width: 1 }, ticks: { stroke: "#2c3640" },
          // UTC, as the record and the events: hh:mm:ss.
          values: (u, splits) => splits.map((v) => new Date(v * 1000).toISOString().slice(11, 19)) },
        { stroke: "#8a97a5", grid: { stroke: "#2c3640", width: 1 }, ticks: { stroke: "#2c3640" }, label: unit, size: 60 },
      ],
    };
  }
  function buildCharts() {
    const capacity = Math.min(30000, Math.ceil(LIVE_WINDOW_S * (config.telemetry_rate_hz || 10)));
    for (const p of PLOTS) {
      for (const [set, prefix] of [[live, "plot-"], [history, "history-"]]) {
        const target = $(prefix + p.key);
        target.replaceChildren();
        const width = Math.max(320, target.clientWidth || 600);
        set.charts[p.key] = new uPlot(chartOptions(p.title, p.unit, width), [[], ...axisNames.map(() => [])], target);
      }
      live.rings[p.key] = new Ring(capacity, axisNames.length);
    }
    const resize = new ResizeObserver(() => {
      for (const set of [live, history])
        for (const p of PLOTS) {
          const target = $((set === live ? "plot-" : "history-") + p.key);
          const w = Math.max(320, target.clientWidth);
          if (set.charts[p.key] && Math.abs(set.charts[p.key].width - w) > 2) set.charts[p.key].setSize({ width: w, height: 210 });
        }
    });
    resize.observe($("plots-panel"));
  }
  function addSample(s) {
    if (!Array.isArray(s.axes) || !finite(s.time)) return;
    for (const p of PLOTS) {
      const ring = live.rings[p.key];
      if (!ring) return;
      if (s.time <= ring.lastTime()) {
        if (s.time < ring.lastTime() - 1) ring.clear();  // the service's clock went back (a restart)
        else continue;
      }
      const values = [s.time];
      for (let i = 0; i < axisNames.length; ++i) {
        const a = s.axes[i];
        const v = a ? p.value(a) : NaN;
        values.push(finite(v) ? v : NaN);
      }
      ring.push(values);
    }
    live.samples += 1;
    live.lastSample = s;
    live.dirty = true;
  }
  // Drawing at most 10 times a second, and only while the page is visible (the rings go on filling).
  function frame(now) {
    if (live.dirty && now - live.lastDraw >= 100) {
      const t0 = performance.now();
      live.dirty = false;
      live.lastDraw = now;
      for (const p of PLOTS) if (live.charts[p.key]) live.charts[p.key].setData(live.rings[p.key].view());
      const s = live.lastSample;
      if (s) {
        showAxes(s.axes);
        showCarriage(s.axes);
        if ("pose" in s) showPose(s.pose, s.pose_reason);
        showState(s);
      }
      bounded(live.drawMs, performance.now() - t0);
    }
    requestAnimationFrame(frame);
  }

  // ---- history from the record ----------------------------------------------------------------------------
  const toInput = (t) => new Date(t * 1000).toISOString().slice(0, 19);
  const fromInput = (v) => Date.parse(v + "Z") / 1000;
  async function loadHistory() {
    const from = fromInput($("history-from").value), to = fromInput($("history-to").value);
    const note = $("history-note");
    if (!finite(from) || !finite(to) || !(to > from)) {
      note.textContent = "give a range: from before to (UTC)";
      return;
    }
    const interval = Math.max(0, (to - from) / 2000);  // at most ~2000 points per axis
    note.textContent = "loading…";
    // The record answers in pages (2 000 rows at most): followed by their cursor to the range's end.
    const rowsIn = [];
    history.url = `/api/v1/telemetry?from=${from}&to=${to}&format=json&interval_s=${interval.toFixed(3)}`;
    try {
      let page = await get(history.url);
      for (;;) {
        for (const r of page.rows) rowsIn.push(r);
        if (page.next === null || rowsIn.length > 200000) break;
        page = await get(`${history.url}&after=${encodeURIComponent(page.next)}`);
      }
    } catch (e) {
      note.textContent = e.message;
      return;
    }
    // Rows are per axis per sample: gather them by time.
    const index = new Map(axisNames.map((n, i) => [n, i]));
    const data = {};
    for (const p of PLOTS) data[p.key] = [[], ...axisNames.map(() => [])];
    let last = null;
    for (const r of rowsIn) {
      const i = index.get(r.axis);
      if (i === undefined) continue;
      if (last === null || Math.abs(r.time - last) > 1e-6) {
        last = r.time;
        for (const p of PLOTS) {
          data[p.key][0].push(r.time);
          for (let k = 1; k <= axisNames.length; ++k) data[p.key][k].push(null);
        }
      }
      for (const p of PLOTS) {
        const d = data[p.key];
        d[i + 1][d[0].length - 1] = p.value(r);
      }
    }
    for (const p of PLOTS) history.charts[p.key].setData(data[p.key]);
    const n = data.position[0].length;
    note.textContent = n ? `${n} samples, ${utc(data.position[0][0])} to ${utc(data.position[0][n - 1])}` +
      (interval > 0.1 ? ` (one every ${interval.toFixed(1)} s)` : "") : "the record holds no samples in this range";
  }

  // ---- events ----------------------------------------------------------------------------------------------
  let lastEventId = 0;
  function addEvent(e) {
    if (!e || !(e.id > lastEventId)) return;
    lastEventId = e.id;
    const li = el("li", "ev-" + e.kind);
    li.dataset.id = e.id;
    li.append(el("span", "ev-time", utc(e.time)), el("span", "ev-kind", e.kind));
    if (e.axis) li.append(el("span", "alarm-axis", e.axis));
    li.append(el("span", "ev-text", e.text));
    const list = $("events");
    list.prepend(li);
    while (list.children.length > MAX_EVENTS) list.lastChild.remove();
    if (e.kind === "completion" && e.command) completed(e.command, e.completion || "done", null);
    refreshSoon();
  }

  // ---- the status (state, faults, pose, control source): polled, and at once after each event -------------
  let refreshTimer = null;
  function refreshSoon() {
    if (refreshTimer) return;
    refreshTimer = setTimeout(() => { refreshTimer = null; refresh(); }, 100);
  }
  async function refresh() {
    try {
      status = await get("/api/v1/status");
    } catch (e) {
      return;
    }
    showState(status);
    showAlarms(status);
    showAxes(status.axes);
    showCarriage(status.axes);
    showPose(status.pose, status.pose_reason);
    showControlSource(status);
  }

  // ---- the stream ------------------------------------------------------------------------------------------
  let streamUp = false, backoff = 500;
  function connect() {
    const url = (location.protocol === "https:" ? "wss://" : "ws://") + location.host + "/api/v1/stream";
    // A browser cannot set Authorization on a WebSocket: the token, when there is one, goes as a subprotocol.
    const ws = new WebSocket(url, token ? ["dishmotion", "bearer." + token] : ["dishmotion"]);
    const link = $("link");
    ws.onopen = () => {
      streamUp = true;
      backoff = 500;
      link.textContent = "live";
      link.className = "link link-up";
    };
    ws.onmessage = (m) => {
      let msg;
      try { msg = JSON.parse(m.data); } catch (e) { return; }
      if (msg.type === "sample") addSample(msg);
      else if (msg.type === "event") addEvent(msg);
      else if (msg.type === "status" && msg.status) { status = msg.status; refreshSoon(); }
    };
    ws.onclose = () => {
      streamUp = false;
      link.textContent = "stream lost: reconnecting";
      link.className = "link link-down";
      setTimeout(connect, backoff);
      backoff = Math.min(10000, backoff * 2);
    };
  }

  // ---- the controls ----------------------------------------------------------------------------------------
  function number(id, what) {
    const v = Number($(id).value);
    if (!Number.isFinite(v) || $(id).value.trim() === "") throw new Error(`${what}: '${$(id).value}' is not a number`);
    return v;
  }
  function wire(id, make) {
    $(id).addEventListener("click", () => {
      let c;
      try { c = make(); } catch (e) {
        const li = answerLine(e.message);
        li.className = "error";
        return;
      }
      command(c[0], c[1]);
    });
  }
  function buildControls() {
    document.body.classList.add("kind-" + config.kind);
    for (const b of document.querySelectorAll("button[data-command]"))
      b.addEventListener("click", () => command(b.dataset.command, {}));
    $("stop").addEventListener("click", () => command("stop", {}));
    if (config.kind === "xy") {
      wire("point", () => ["point", { az_deg: number("point-az", "azimuth"), el_deg: number("point-el", "elevation") }]);
      wire("track", () => ["track", { ra_deg: number("track-ra", "RA"), dec_deg: number("track-dec", "Dec") }]);
      return;
    }
    const setup = $("setup-receiver"), fcReceiver = $("fc-receiver");
    for (const r of config.receivers) {
      const o = el("option", null, `${r.code} (${r.focus})`);
      o.value = r.code;
      setup.append(o);
    }
    const fillFocus = () => {
      fcReceiver.replaceChildren();
      for (const r of config.receivers.filter((r) => r.focus === $("fc-to").value)) {
        const o = el("option", null, r.code);
        o.value = r.code;
        fcReceiver.append(o);
      }
    };
    $("fc-to").addEventListener("change", fillFocus);
    fillFocus();
    const offsetAxis = $("offset-axis");
    const offsetUnits = new Map();
    for (const a of config.axes) { offsetUnits.set(a.name + "_mm", "mm"); }
    for (const v of ["x_mm", "y_mm", "z_mm", "theta_x_deg", "theta_y_deg"]) offsetUnits.set(v, v.endsWith("_deg") ? "°" : "mm");
    for (const [key, unit] of offsetUnits) {
      const o = el("option", null, key.replace(/_(mm|deg)$/, "") + (key.startsWith("theta") || ["x_mm", "y_mm", "z_mm"].includes(key) ? " (pose)" : ""));
      o.value = key;
      offsetAxis.append(o);
    }
    offsetAxis.addEventListener("change", () => { $("offset-unit").textContent = offsetUnits.get(offsetAxis.value); });
    wire("setup", () => ["setup", { receiver: setup.value }]);
    wire("set-elevation", () => ["set_elevation", { elevation_deg: number("elevation-deg", "elevation") }]);
    wire("tracking-on", () => ["elevation_tracking", { on: true }]);
    wire("tracking-off", () => ["elevation_tracking", { on: false }]);
    wire("set-offset", () => ["set_offset", { kind: $("offset-kind").value, [offsetAxis.value]: number("offset-value", "offset") }]);
    wire("clear-offsets", () => ["clear_offset", { kind: $("offset-kind").value, axis: "ALL" }]);
    wire("beam-switch", () => ["beam_switch", { throw_deg: number("bs-throw", "throw"), about: $("bs-about").value,
      dwell_s: number("bs-dwell", "dwell"), cycles: number("bs-cycles", "cycles") }]);
    wire("focus-change", () => ["focus_change", { to: $("fc-to").value, receiver: fcReceiver.value }]);
  }

  // ---- start -----------------------------------------------------------------------------------------------
  async function start() {
    try {
      config = await get("/api/v1/config");
    } catch (e) {
      $("link").textContent = "cannot read the configuration: " + e.message;
      setTimeout(start, 2000);
      return;
    }
    axisNames = config.axes.map((a) => a.name);
    $("positioner").textContent = config.positioner + (config.simulated ? " (simulated drives)" : "");
    $("version").textContent = config.version || "";
    document.title = `dishmotiond: ${config.positioner}`;
    if (config.kind === "xy") {
      try { sky = await get("/api/v1/sky"); } catch (e) { sky = null; }
    }
    buildAxes();
    buildDiagram();
    buildControls();
    buildCharts();
    try {
      for (const e of await get("/api/v1/events?last=50")) addEvent(e);
    } catch (e) { /* shown when the stream connects */ }
    await refresh();
    const t = (status && status.time) || Date.now() / 1000;
    $("history-to").value = toInput(t);
    $("history-from").value = toInput(t - 600);
    $("history-load").addEventListener("click", loadHistory);
    connect();
    setInterval(refresh, 1000);
    requestAnimationFrame(frame);
    // For the tests and for a console: the plots' instances and the sample count (read, not used).
    window.dishmotionPage = { live, history, get samples() { return live.samples; }, digits: DIGITS };
  }
  document.addEventListener("DOMContentLoaded", start);
})();
