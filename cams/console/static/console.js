// The CAMS console page: draws what the console sends on /ws, sends the operator's commands.
// Plain JavaScript, no build step. Commands carry the token from the URL's fragment
// (#token=...) or the token field; the console refuses any command without it.
"use strict";

const SVGNS = "http://www.w3.org/2000/svg";
const COLOURS = { working: "#1565c0", idle: "#fafafa", stopped: "#d32f2f", out: "#8e24aa", lost: "#212121",
                  depleted: "#ff8f00", ended: "#757575", joining: "#bdbdbd" };
const $ = (id) => document.getElementById(id);
const state = { site: null, size: 1, robots: {}, tasks: {}, pending: {}, next: 1, verbs: [],
                shown: 0, frames: null, zones: "", corners: null };
window.camsDrawn = [];  // [sim t of the frame, robot t, wall ms drawn, wall ms the console had it]

const token = new URLSearchParams(location.hash.slice(1)).get("token");
if (token) $("token").value = token;
history.replaceState(null, "", location.pathname);  // the token leaves the address bar

function el(tag, attrs, parent) {
  const e = document.createElementNS(SVGNS, tag);
  for (const [k, v] of Object.entries(attrs || {})) e.setAttribute(k, v);
  if (parent) parent.appendChild(e);
  return e;
}
function cell(tr, cls) { const td = tr.insertCell(); if (cls) td.className = cls; return td; }
function button(td, text, verb, fields) {
  const b = document.createElement("button");
  b.textContent = text; b.dataset.verb = verb;
  b.onclick = () => command(verb, fields);
  td.appendChild(b); return b;
}
function put(node, text) {  // only what changed: fewer layouts on a slow machine
  if (node._said !== text) { node.textContent = text; node.title = text; node._said = text; }
}
function bar(td) { td.innerHTML = '<span class="bar"><i></i></span> <span></span>'; }
function setBar(td, f, low) {
  const pc = (100 * f).toFixed(0) + "%";
  if (td._said === pc + low) return;
  td._said = pc + low;
  td.firstChild.className = "bar" + (low ? " low" : "");
  td.firstChild.firstChild.style.width = pc;
  td.lastChild.textContent = pc;
}

// -- the map ------------------------------------------------------------------------------
function setup(site) {
  state.site = site;
  state.verbs = site.verbs || [];
  document.body.classList.toggle("readonly", !site.live);
  $("mission").textContent = site.mission;
  const [x0, y0, x1, y1] = site.extent, w = x1 - x0, h = y1 - y0;
  state.size = Math.max(w, h);
  const map = $("map");
  map.setAttribute("viewBox", `${x0} ${-y1} ${w} ${h}`);
  const img = $("terrain");
  img.setAttribute("href", site.hillshade);
  for (const [k, v] of Object.entries({ x: x0, y: -y1, width: w, height: h })) img.setAttribute(k, v);
  const font = state.size / 70, zones = $("zones"), places = $("places"), chargers = $("chargers");
  const zone = { fill: "rgba(211,47,47,0.25)", stroke: "#b71c1c", "stroke-width": font / 6 };
  for (const z of site.zones) {
    if (z.circle) el("circle", { cx: z.circle[0], cy: -z.circle[1], r: z.circle[2], ...zone }, zones);
    else el("polygon", { points: z.polygon.map(([x, y]) => `${x},${-y}`).join(" "), ...zone }, zones);
  }
  for (const t of site.tasks) {
    t.points.forEach(([x, y], i) => {
      el("rect", { x: x - font / 3, y: -y - font / 3, width: 2 * font / 3, height: 2 * font / 3,
                   fill: "#6d4c41", opacity: 0.8 }, places);
      if (i === 0) label(places, x + font / 2, y - font / 3, t.id, font * 0.8, "#4e342e");
    });
  }
  for (const c of site.chargers) {
    el("rect", { x: c.at[0] - font / 2, y: -c.at[1] - font / 2, width: font, height: font,
                 fill: "#2e7d32", stroke: "#fff", "stroke-width": font / 8 }, chargers);
    label(chargers, c.at[0] + font * 0.7, c.at[1] - font / 3, `${c.id} ⚡${c.slots}`, font * 0.8, "#1b5e20");
  }
  const tbody = $("robots-table").tBodies[0];
  for (const r of site.robots) {
    const s = Math.max(r.radius * 1.2, state.size / 60);
    const g = el("g", { id: "robot-" + r.id, class: "robot", visibility: "hidden" }, $("robots"));
    el("path", { d: `M ${s} 0 L ${-0.7 * s} ${0.65 * s} L ${-0.35 * s} 0 L ${-0.7 * s} ${-0.65 * s} Z`,
                 stroke: "#111", "stroke-width": s / 8 }, g);
    const path = el("polyline", { fill: "none", stroke: "#0d47a1", "stroke-width": s / 5,
                                  "stroke-dasharray": `${s / 2} ${s / 3}`, opacity: 0.7 }, $("paths"));
    const text = label($("labels"), 0, 0, r.id, font, "#111");
    text.setAttribute("visibility", "hidden");
    const tr = tbody.insertRow(); tr.id = "row-" + r.id;
    put(cell(tr), r.id);
    const chip = document.createElement("span"); chip.className = "chip"; cell(tr).appendChild(chip);
    const task = cell(tr), charge = cell(tr), v = cell(tr, "num"), cmds = cell(tr, "commands");
    if (r.battery) bar(charge);
    button(cmds, "Stop", "stop", { robot: r.id });
    button(cmds, "Release", "release", { robot: r.id });
    const out = button(cmds, "Out", "decommission", {});
    out.title = "take it out of service (its task reassigned, or finished first)";
    out.onclick = () => command("decommission",
      { robot: r.id, mode: $("finish-first").checked ? "finish" : "reassign" });
    button(cmds, "In", "recommission", { robot: r.id }).title = "back into service";
    state.robots[r.id] = { g, path, text, chip, task, charge, v, s };
  }
  const legend = $("legend");
  legend.textContent = "";
  const keys = [...Object.entries(COLOURS).map(([k, c]) => ["▲", c, k]),
                ["■", "#b71c1c", "prohibited"], ["■", "#2e7d32", "charger"], ["■", "#6d4c41", "task place"]];
  for (const [mark, colour, text] of keys) {
    const span = document.createElement("span"), b = document.createElement("b");
    b.textContent = mark; b.style.color = colour; b.style.webkitTextStroke = "0.6px #333";
    span.append(b, " " + text); legend.appendChild(span);
  }
  for (const b of document.querySelectorAll("button[data-verb]"))
    b.disabled = !state.verbs.includes(b.dataset.verb);
  $("dispatch").hidden = !state.verbs.includes("add");
  const select = $("behavior");
  select.innerHTML = "";
  for (const [name, text] of Object.entries(site.templates || {})) {
    const o = document.createElement("option"); o.value = name; o.textContent = name; select.appendChild(o);
    if (!$("tasks-text").value) $("tasks-text").value = text;
  }
  select.onchange = () => { $("tasks-text").value = site.templates[select.value]; };
}

function label(parent, x, y, text, size, colour) {
  const t = el("text", { x, y: -y, "font-size": size, "stroke-width": size / 5, fill: colour }, parent);
  t.textContent = text;
  return t;
}

// -- a frame ------------------------------------------------------------------------------
function draw(f) {
  const speed = f.speed == null ? "" : ` · ${f.speed.toFixed(1)}× real time`;
  $("clock").textContent = `t = ${f.t.toFixed(1)} s${speed}`;
  const status = $("status");
  status.textContent = f.ended ? "ended" : state.site.live ? "live" : "replay";
  status.className = "status " + status.textContent;
  for (const r of f.robots) drawRobot(r);
  drawTasks(f.tasks);
  drawClosed(f.zones || []);
  if (f.log) addLog(f.log, f.replace);
  if (state.site.live) socket.send('{"type":"ack"}');  // drawn: the console may send the next
  requestAnimationFrame(() => {
    const first = f.robots[0];
    window.camsDrawn.push([f.t, first ? first.t : f.t, Date.now(), (f.wall || 0) * 1000]);
    if (window.camsDrawn.length > 20000) window.camsDrawn.splice(0, 10000);
  });
}

function drawRobot(r) {
  const d = state.robots[r.id];
  if (!d) return;
  if (d.chip._said !== r.state) {
    d.chip.style.background = COLOURS[r.state];
    d.chip.style.color = r.state === "idle" || r.state === "joining" ? "#333" : "#fff";
  }
  put(d.chip, r.state);
  put(d.task, r.task || "–");
  put(d.v, Math.abs(r.v) < 0.005 ? "0.00" : r.v.toFixed(2));
  if (r.charge != null && d.charge.firstChild) setBar(d.charge, r.charge, r.charge < 0.2);
  if (!r.pose) return;
  const [x, y, th] = r.pose;
  d.g.setAttribute("transform", `translate(${x} ${-y}) rotate(${(-th * 180) / Math.PI})`);
  d.g.setAttribute("visibility", "visible");
  d.g.firstChild.setAttribute("fill", COLOURS[r.state]);
  d.g.dataset.state = r.state;
  d.g.dataset.t = r.t;  // the state's simulated time: what is drawn is its pose
  d.text.setAttribute("x", x + d.s * 0.9);
  d.text.setAttribute("y", -y - d.s * 0.9);
  d.text.setAttribute("visibility", "visible");
  d.path.setAttribute("points", r.ahead.map(([px, py]) => `${px},${-py}`).join(" "));
}

function drawTasks(tasks) {
  const tbody = $("tasks-table").tBodies[0];
  for (const t of tasks) {
    let d = state.tasks[t.id];
    if (!d) {
      const tr = tbody.insertRow(); tr.id = "task-" + t.id;
      put(cell(tr), t.id);
      tr.title = t.behavior;
      d = state.tasks[t.id] = { tr, state: cell(tr), holder: cell(tr), progress: cell(tr),
                                priority: cell(tr, "num"), waiting: cell(tr, "num") };
      bar(d.progress);
      const cmds = cell(tr, "commands");
      button(cmds, "Cancel", "cancel", { task: t.id });
      button(cmds, "Forfeit", "forfeit", { task: t.id });
      const up = button(cmds, "▲", "priority", {});
      up.onclick = () => command("priority", { task: t.id, priority: state.tasks[t.id].prio + 1 });
      up.title = "raise its priority";
      for (const b of cmds.querySelectorAll("button")) b.disabled = !state.verbs.includes(b.dataset.verb);
    }
    d.prio = t.priority;
    d.tr.dataset.state = t.state;
    put(d.state, t.state);
    put(d.holder, t.holder || "–");
    setBar(d.progress, t.progress, false);
    put(d.priority, String(t.priority));
    put(d.waiting, t.state === "ready" || t.state === "underway" ? t.waiting.toFixed(0) : "");
  }
}

function drawClosed(zones) {
  const said = JSON.stringify(zones);
  if (said === state.zones) return;
  state.zones = said;
  const g = $("closed"), list = $("closed-list"), font = state.size / 70;
  g.textContent = ""; list.textContent = "";
  for (const z of zones) {
    el("polygon", { points: z.polygon.map(([x, y]) => `${x},${-y}`).join(" "), fill: "rgba(230,81,0,0.25)",
                    stroke: "#e65100", "stroke-width": font / 5, "stroke-dasharray": `${font / 2} ${font / 3}` }, g);
    label(g, z.polygon[0][0], z.polygon[0][1], `${z.id} (closed)`, font * 0.8, "#bf360c");
    const li = document.createElement("li");
    li.append(z.id + " ");
    button(li, "Open", "open", { zone: z.id }).disabled = !state.verbs.includes("open");
    list.appendChild(li);
  }
  $("zones-list").hidden = zones.length === 0;
}

// -- closing a zone: corners clicked on the map -----------------------------------------
function drawMode(on) {
  state.corners = on ? [] : null;
  $("map").classList.toggle("drawing", on);
  for (const id of ["draw-done", "draw-cancel", "draw-hint"]) $(id).hidden = !on;
  $("draw").hidden = on;
  $("drawing").setAttribute("points", "");
}
$("draw").onclick = () => drawMode(true);
$("draw-cancel").onclick = () => drawMode(false);
$("draw-done").onclick = () => {
  const corners = state.corners;
  if (corners.length < 3) { reply("no", "a zone needs at least 3 corners"); return; }
  const zone = prompt("the zone's id (letters, digits, - and _)", "closed-1");
  drawMode(false);
  if (zone) command("close", { zone, polygon: corners });
};
$("map").addEventListener("click", (ev) => {
  if (!state.corners) return;
  const map = $("map"), p = new DOMPoint(ev.clientX, ev.clientY).matrixTransform(map.getScreenCTM().inverse());
  state.corners.push([+p.x.toFixed(2), +(-p.y).toFixed(2)]);
  $("drawing").setAttribute("points", state.corners.map(([x, y]) => `${x},${-y}`).join(" "));
});

function addLog(lines, replace) {
  const log = $("log");
  if (replace) log.innerHTML = "";
  for (const line of lines) {
    const li = document.createElement("li");
    li.className = line.kind + (/refused/.test(line.text) ? " refused" : "");
    li.innerHTML = `<span class="t"></span><span></span>`;
    li.firstChild.textContent = line.t.toFixed(1) + " s";
    li.lastChild.textContent = line.text;
    log.insertBefore(li, log.firstChild);
  }
  while (log.children.length > 300) log.removeChild(log.lastChild);
}

// -- commands -----------------------------------------------------------------------------
function command(verb, fields) {
  const id = state.next++;
  const what = [verb, fields.robot || fields.task || fields.zone ||
                (verb === "stop" || verb === "release" ? "all" : "")]
    .join(" ").trim();
  state.pending[id] = what;
  reply("wait", `${what}: sent…`);
  socket.send(JSON.stringify({ type: "command", id, token: $("token").value, verb, ...fields }));
}

function reply(kind, text) {
  const r = $("reply");
  r.className = "reply " + kind;
  r.textContent = text;
}

for (const b of document.querySelectorAll("header button[data-verb]"))
  b.onclick = () => command(b.dataset.verb, b.dataset.verb === "stop" || b.dataset.verb === "release" ? { robot: null } : {});
$("key").onsubmit = (ev) => ev.preventDefault();
$("send-tasks").onclick = () => command("add", { tasks: $("tasks-text").value });

// -- a recording: the time slider ---------------------------------------------------------
function timeline(msg) {
  state.frames = msg.times;
  $("timeline").hidden = false;
  const slider = $("slider");
  slider.max = msg.times.length - 1;
  slider.oninput = () => seek(+slider.value);
  let timer = null;
  $("play").onclick = () => {
    if (timer) { clearInterval(timer); timer = null; $("play").textContent = "▶"; return; }
    $("play").textContent = "⏸";
    timer = setInterval(() => {
      if (+slider.value >= +slider.max) { clearInterval(timer); timer = null; $("play").textContent = "▶"; return; }
      slider.value = +slider.value + 1; seek(+slider.value);
    }, 1000 * msg.step);
  };
}
function seek(i) {
  $("at").textContent = state.frames[i].toFixed(1) + " s";
  socket.send(JSON.stringify({ type: "seek", id: state.next++, frame: i }));
}

// -- the socket ---------------------------------------------------------------------------
const socket = new WebSocket((location.protocol === "https:" ? "wss://" : "ws://") + location.host + "/ws");
socket.onmessage = (ev) => {
  const msg = JSON.parse(ev.data);
  if (msg.type === "site") setup(msg);
  else if (msg.type === "frame") draw(msg);
  else if (msg.type === "timeline") timeline(msg);
  else if (msg.type === "reply" && msg.id in state.pending) {
    const what = state.pending[msg.id]; delete state.pending[msg.id];
    reply(msg.ok ? "ok" : "no", `${what}: ${msg.reason}`);
  } else if (msg.type === "reply" && msg.frame) draw(msg.frame);
};
socket.onclose = () => {
  const status = $("status");
  if (status.textContent !== "ended") { status.textContent = "offline"; status.className = "status"; }
  for (const [id, what] of Object.entries(state.pending)) {
    reply("no", `${what}: no answer, the console is gone (offline)`);
    delete state.pending[id];
  }
  for (const b of document.querySelectorAll("button[data-verb]")) b.disabled = true;
};
