// quad-sitl view: the page. One websocket to the view server (view_server.py): frames come
// down (new plotted rows, the vehicle's state, its events), requests go up and are answered
// by id. Rows are NED as MAVLink sends them; toFrame turns them into the paper's frame.
"use strict";

const QuadView = (() => {
  const AXES = ["x", "y", "z", "roll", "pitch", "yaw"];
  const UNITS = { x: "m", y: "m", z: "m", roll: "rad", pitch: "rad", yaw: "rad" };
  // NWU and FLU against NED and FRD: a half turn about x flips y, z, pitch and yaw.
  const PAPER_SIGN = { x: 1, y: -1, z: -1, roll: 1, pitch: -1, yaw: -1 };
  const GAINS = [
    ["POS_X_KP", "k_x^p"], ["POS_X_KD", "k_x^d"], ["POS_Y_KP", "k_y^p"], ["POS_Y_KD", "k_y^d"],
    ["POS_Z_KP", "k_z^p"], ["POS_Z_KD", "k_z^d"], ["ATT_ROLL_KP", "K_φ^p"],
    ["ATT_ROLL_KD", "K_φ^d"], ["ATT_PITCH_KP", "K_θ^p"], ["ATT_PITCH_KD", "K_θ^d"],
    ["ATT_YAW_KP", "K_ψ^p"], ["ATT_YAW_KD", "K_ψ^d"],
  ];
  const PANEL_HZ = 5; // status, metrics, track and gains are redrawn this often; the plots at every frame
  const STEP_DEFAULTS = { x: 1, y: 1, z: 1, roll: 0.1, pitch: 0.1, yaw: 0.5 };

  // --- pure functions (tests/test_view.py calls them in the browser) -------------------

  /** A value typed for parameter `name`: {ok, value} or {ok: false, error} naming the range. */
  function checkSetting(name, text, spec) {
    const range = `range ${spec.min}..${spec.max}`;
    const trimmed = String(text).trim();
    if (trimmed === "" || !/^[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$/.test(trimmed)) {
      return { ok: false, error: `${name}: "${text}" is not a number (${range})` };
    }
    const value = Number(trimmed);
    if (!Number.isFinite(value)) return { ok: false, error: `${name}: not finite (${range})` };
    if (value < spec.min || value > spec.max) {
      return { ok: false, error: `${name}: ${value} is outside ${range}` };
    }
    if (spec.int && !Number.isInteger(value)) {
      return { ok: false, error: `${name}: ${value} is not a whole number (${range})` };
    }
    return { ok: true, value };
  }

  /** A NED value of `axis` in `frame` ("paper" or "ned"); null stays null. */
  function toFrame(axis, value, frame) {
    if (value === null) return null;
    return frame === "paper" ? PAPER_SIGN[axis] * value : value;
  }

  /** Drop the rows of `buf` (arrays of columns, column 0 the time) older than `span` s. */
  function trimWindow(buf, span) {
    const t = buf[0];
    if (!t.length) return;
    const cut = t[t.length - 1] - span;
    let i = 0;
    while (i < t.length && t[i] < cut) i++;
    if (i) for (const col of buf) col.splice(0, i);
  }

  function appendRows(buf, rows) {
    for (const r of rows) for (let i = 0; i < buf.length; i++) buf[i].push(r[i]);
  }

  // --- state ---------------------------------------------------------------------------

  const state = {
    ws: null, hello: null, nextId: 1, pending: new Map(), frame: "paper",
    pos: [[], [], [], [], [], [], []], att: [[], [], [], [], [], [], []],
    plots: {}, params: {}, stats: { frames: 0, draws: 0, plotMs: 0, drawMs: 0, echoes: {} }, dirty: false,
    lastFrame: null, track: [], panelAt: -Infinity,
  };
  const $ = (id) => document.getElementById(id);

  function send(op, fields = {}) {
    return new Promise((resolve) => {
      if (!state.ws || state.ws.readyState !== WebSocket.OPEN) {
        resolve({ ok: false, text: "not connected to the view server: nothing sent" });
        return;
      }
      const id = state.nextId++;
      state.pending.set(id, resolve);
      state.ws.send(JSON.stringify({ id, op, ...fields }));
    });
  }

  function say(text, bad = false) {
    const li = document.createElement("li");
    li.textContent = text;
    if (bad) li.className = "msg";
    const list = $("events");
    list.appendChild(li);
    while (list.children.length > 200) list.removeChild(list.firstChild);
    list.scrollTop = list.scrollHeight;
  }

  // --- the websocket -------------------------------------------------------------------

  function connect() {
    const ws = new WebSocket(`ws://${location.host}/ws`);
    state.ws = ws;
    ws.onmessage = (ev) => onMessage(JSON.parse(ev.data));
    ws.onclose = () => {
      showLink("view server lost: reconnecting", false);
      setTimeout(connect, 1000);
    };
  }

  function onMessage(msg) {
    if (msg.hello) return onHello(msg);
    if ("reply" in msg) {
      const resolve = state.pending.get(msg.reply);
      state.pending.delete(msg.reply);
      if (resolve) resolve(msg);
      else if (!msg.ok) say(msg.text, true);
      return;
    }
    onFrame(msg);
  }

  function onHello(msg) {
    state.hello = msg;
    state.pos.forEach((c) => (c.length = 0));
    state.att.forEach((c) => (c.length = 0));
    buildGains(msg.settable);
    showAnalysis(msg.analysis);
  }

  function onFrame(f) {
    state.stats.frames++;
    if (f.reset) {
      state.pos.forEach((c) => (c.length = 0));
      state.att.forEach((c) => (c.length = 0));
    }
    appendRows(state.pos, f.pos);
    appendRows(state.att, f.att);
    const span = state.hello ? state.hello.history_s : 20;
    trimWindow(state.pos, span);
    trimWindow(state.att, span);
    for (const e of f.events) {
      if (e.kind === "echo") showEcho(e.name, e.value);
      else say(e.text);
    }
    if (f.track) state.track = f.track;
    state.lastFrame = f;
    state.params = f.params;
    if (!state.dirty) {
      state.dirty = true;
      requestAnimationFrame(draw);
    }
  }

  // --- drawing ---------------------------------------------------------------------------

  function buildPlots() {
    const box = $("plots");
    const width = Math.max(260, Math.floor((box.clientWidth - 20) / 3));
    AXES.forEach((axis, i) => {
      const div = document.createElement("div");
      box.appendChild(div);
      state.plots[axis] = new uPlot({
        title: `${axis} [${UNITS[axis]}]`, width, height: 170,
        scales: { x: { time: false }, y: { range: paddedRange(i < 3 ? 0.2 : 0.05) } },
        legend: { show: false },
        series: [{}, { label: "reference", stroke: "#888", dash: [6, 4], width: 1.5 },
          { label: "response", stroke: "#1565c0", width: 1.5 }],
        axes: [{ label: "t [s]" }, { size: 56 }],
      }, [[], [], []], div);
    });
  }

  /** A y range around the data, at least `span` wide, so a flat line is not a 0..100 axis. */
  function paddedRange(span) {
    return (u, min, max) => {
      if (min === null || max === null) return [-span / 2, span / 2];
      const mid = (min + max) / 2;
      const half = Math.max(span, (max - min) * 1.1) / 2;
      return [mid - half, mid + half];
    };
  }

  function draw() {
    state.dirty = false;
    const f = state.lastFrame;
    if (!f) return;
    const started = performance.now();
    AXES.forEach((axis, i) => {
      const buf = i < 3 ? state.pos : state.att;
      const k = i % 3;
      const sign = state.frame === "paper" ? PAPER_SIGN[axis] : 1;
      const ref = buf[1 + 2 * k].map((v) => (v === null ? null : sign * v));
      const resp = buf[2 + 2 * k].map((v) => (v === null ? null : sign * v));
      state.plots[axis].setData([buf[0].slice(), ref, resp]);
    });
    state.stats.draws++;
    state.stats.plotMs += performance.now() - started;
    // The rest changes slowly: written at most PANEL_HZ, so the page repaints little but plots.
    if (started - state.panelAt < 1000 / PANEL_HZ) return;
    state.panelAt = started;
    showStatus(f);
    showMetrics(f.metrics);
    drawTrack(f);
    const params = JSON.stringify(f.params);
    if (params !== state.shownParams || document.activeElement.tagName === "INPUT") {
      state.shownParams = params;
      fillGains(f.params);
      fillDisturbance(f.params);
    }
    state.stats.drawMs += performance.now() - started;
  }

  // Text and markup are written only when they change: a page redrawn 25 times a second
  // otherwise spends its time in style and layout, on the vehicle's machine.
  function setText(id, text) {
    const e = $(id);
    if (e.textContent !== text) e.textContent = text;
  }

  function showLink(text, ok) {
    setText("link", text);
    const link = $("link");
    if (link.className !== (ok ? "ok" : "lost")) link.className = ok ? "ok" : "lost";
  }

  function showStatus(f) {
    if (f.connected) showLink(`system ${f.status.sysid} connected`, true);
    else showLink(f.lost ? "vehicle lost" : "waiting for a vehicle", false);
    setText("mode", f.status.mode ? `mode ${f.status.mode}` : "");
    setText("armed", f.connected ? (f.status.armed ? "ARMED" : "disarmed") : "");
    setText("clock", `t ${f.t.toFixed(1)} s`);
  }

  function fmt(v, digits = 2) {
    return v === null || v === undefined ? "…" : Number(v).toFixed(digits);
  }

  function showMetrics(m) {
    const body = $("metrics").tBodies[0];
    if (!m) {
      if (!body.rows.length) body.innerHTML = "<tr><td>no step yet</td></tr>";
      return;
    }
    const sign = state.frame === "paper" ? PAPER_SIGN[m.axis] : 1;
    const rows = [
      ["axis", `${m.axis}, ${fmt(sign * m.amplitude, 3)} ${UNITS[m.axis]}`],
      ["elapsed", `${fmt(m.elapsed_s, 1)} s`],
      ["percent error", `${fmt(m.percent_error)} %`],
      ["settling (2 %)", m.settling_time_s === null ? "settling…" : `${fmt(m.settling_time_s)} s`],
      ["overshoot", `${fmt(m.overshoot_pct)} %`],
      ["rise (10-90 %)", m.rise_time_s === null ? "rising…" : `${fmt(m.rise_time_s)} s`],
    ];
    const html = rows.map(([k, v]) => `<tr><td>${k}</td><td>${v}</td></tr>`).join("");
    if (body.innerHTML !== html) body.innerHTML = html;
    $("metrics").dataset.settling = m.settling_time_s === null ? "" : m.settling_time_s;
  }

  function drawTrack(f) {
    const key = `${state.track.length},${state.track.at(-1)},${f.heading.toFixed(2)},${f.mission.length},${f.fence.polygon.length}`;
    if (key === state.trackKey) return;
    state.trackKey = key;
    const c = $("track");
    const g = c.getContext("2d");
    g.clearRect(0, 0, c.width, c.height);
    const pts = state.track.concat(f.mission, f.fence.polygon);
    let r = 5;
    for (const [n, e] of pts) r = Math.max(r, Math.abs(n) * 1.2, Math.abs(e) * 1.2);
    for (const [n, e, rad] of f.fence.circles) r = Math.max(r, (Math.hypot(n, e) + rad) * 1.1);
    const s = c.width / 2 / r;
    const xy = ([n, e]) => [c.width / 2 + e * s, c.height / 2 - n * s]; // east right, north up
    const path = (list, close) => {
      g.beginPath();
      list.forEach((p, i) => (i ? g.lineTo(...xy(p)) : g.moveTo(...xy(p))));
      if (close) g.closePath();
      g.stroke();
    };
    g.strokeStyle = "#c62828";
    if (f.fence.polygon.length) path(f.fence.polygon, true);
    for (const [n, e, rad] of f.fence.circles) {
      g.beginPath();
      g.arc(...xy([n, e]), rad * s, 0, 2 * Math.PI);
      g.stroke();
    }
    g.strokeStyle = "#2e7d32";
    if (f.mission.length) path(f.mission, false);
    g.strokeStyle = "#1565c0";
    if (state.track.length) path(state.track, false);
    const last = state.track[state.track.length - 1];
    if (last) {
      const [px, py] = xy(last);
      const h = f.heading; // NED yaw: 0 north, +π/2 east
      g.beginPath();
      g.moveTo(px + 12 * Math.sin(h), py - 12 * Math.cos(h));
      g.lineTo(px + 5 * Math.sin(h + 2.5), py - 5 * Math.cos(h + 2.5));
      g.lineTo(px + 5 * Math.sin(h - 2.5), py - 5 * Math.cos(h - 2.5));
      g.closePath();
      g.fillStyle = "#1565c0";
      g.fill();
    }
    g.fillStyle = "#666";
    g.fillText(`${r.toFixed(0)} m`, 4, 12);
  }

  // --- gains and analysis -----------------------------------------------------------------

  function buildGains(settable) {
    const body = $("gains").tBodies[0];
    body.innerHTML = "";
    for (const [name, symbol] of GAINS) {
      const spec = settable[name];
      const row = body.insertRow();
      row.innerHTML = `<td>${symbol}</td><td>${name}</td>
        <td><input id="in-${name}" size="7"></td><td><button id="set-${name}">Set</button></td>
        <td>vehicle <span class="echo" id="echo-${name}">…</span></td>
        <td class="msg" id="msg-${name}"></td>`;
      const input = $(`in-${name}`);
      input.title = `range ${spec.min}..${spec.max}`;
      input.oninput = () => { input.dataset.edited = "1"; analyseSoon(); };
      input.onkeydown = (ev) => { if (ev.key === "Enter") setGain(name); };
      $(`set-${name}`).onclick = () => setGain(name);
    }
  }

  function fillGains(params) {
    for (const [name] of GAINS) {
      const input = $(`in-${name}`);
      const busy = input === document.activeElement || input.dataset.edited;
      if (input && !busy && name in params) input.value = +params[name].toPrecision(6);
      const echo = $(`echo-${name}`);
      if (echo && name in params && echo.textContent === "…") echo.textContent = +params[name].toPrecision(6);
    }
  }

  function fillDisturbance(params) {
    for (const name of ["DIST_KIND", "DIST_MAG"]) {
      const input = $(name);
      if (input !== document.activeElement && !input.dataset.edited && name in params) {
        input.value = name === "DIST_KIND" ? String(params[name]) : +params[name].toPrecision(6);
      }
    }
  }

  async function setGain(name) {
    const input = $(`in-${name}`);
    const check = checkSetting(name, input.value, state.hello.settable[name]);
    $(`msg-${name}`).textContent = check.ok ? "" : check.error;
    input.classList.toggle("bad", !check.ok);
    if (!check.ok) return;
    const reply = await send("set", { name, value: check.value });
    $(`msg-${name}`).textContent = reply.ok ? "sent…" : reply.text;
  }

  function showEcho(name, value) {
    state.stats.echoes[name] = value;
    const echo = $(`echo-${name}`);
    if (echo) {
      echo.textContent = +value.toPrecision(6);
      $(`msg-${name}`).textContent = "";
      const input = $(`in-${name}`);
      delete input.dataset.edited;
    }
    if (name === "DIST_MAG" || name === "DIST_KIND") $("dist-msg").textContent = `${name} = ${value}`;
  }

  let analyseTimer = null;
  function analyseSoon() {
    clearTimeout(analyseTimer);
    analyseTimer = setTimeout(analyse, 150);
  }

  async function analyse() {
    const values = {};
    for (const [name] of GAINS) {
      const check = checkSetting(name, $(`in-${name}`).value, state.hello.settable[name]);
      $(`in-${name}`).classList.toggle("bad", !check.ok);
      $(`msg-${name}`).textContent = check.ok ? "" : check.error;
      if (!check.ok) return; // nothing to analyse until every gain is a valid number
      values[name] = check.value;
    }
    if (state.params.ATT_D_MODE !== undefined) values.ATT_D_MODE = state.params.ATT_D_MODE;
    const reply = await send("analyse", { values });
    if (reply.ok) showAnalysis(reply.analysis);
  }

  function showAnalysis(a) {
    const routh = $("routh");
    routh.innerHTML = "";
    for (const axis of ["x", "y"]) {
      const r = a.routh[axis];
      const div = document.createElement("div");
      div.className = r.holds ? "holds" : "fails";
      div.id = `routh-${axis}`;
      const note = a.routh_applies ? "" : " (needed with ATT_D_MODE 1; the error-rate D term in use does not need it)";
      div.textContent = `Routh ${axis}: ${r.text} — ${r.holds ? "holds" : "FAILS"}${r.holds ? "" : note}`;
      routh.appendChild(div);
    }
    const poles = $("poles").tBodies[0];
    poles.innerHTML = "<tr><th>axis</th><th>closed-loop poles [rad/s]</th><th>ζ min</th></tr>";
    for (const [axis, p] of Object.entries(a.poles)) {
      const text = p.poles.map(([re, im]) => (Math.abs(im) < 1e-9 ? re.toFixed(2)
        : `${re.toFixed(2)}${im >= 0 ? "+" : "−"}${Math.abs(im).toFixed(2)}j`)).join(", ");
      const row = poles.insertRow();
      row.className = p.stable ? "" : "unstable";
      row.innerHTML = `<td>${axis}</td><td>${text}${p.stable ? "" : " UNSTABLE"}</td><td>${p.damping.toFixed(2)}</td>`;
    }
    const margins = $("margins").tBodies[0];
    margins.innerHTML = "<tr><th>loop</th><th>gain margin</th><th>phase margin</th><th>crossover</th></tr>";
    for (const m of a.margins) {
      margins.insertRow().innerHTML = `<td>${m.loop}</td>
        <td>${m.gain_margin_db === null ? "∞" : m.gain_margin_db.toFixed(1) + " dB"}</td>
        <td>${m.phase_margin_deg === null ? "∞" : m.phase_margin_deg.toFixed(1) + "°"}</td>
        <td>${m.crossover_rad_s === null ? "—" : m.crossover_rad_s.toFixed(2) + " rad/s"}</td>`;
    }
  }

  // --- controls -----------------------------------------------------------------------------

  function buildControls() {
    const steps = $("steps");
    for (const axis of AXES) {
      const label = document.createElement("label");
      label.innerHTML = `<input id="amp-${axis}" value="${STEP_DEFAULTS[axis]}">
        <button id="step-${axis}">Step ${axis}</button>`;
      steps.appendChild(label);
    }
    for (const axis of AXES) $(`step-${axis}`).onclick = () => step(axis);
    for (const button of document.querySelectorAll("#controls button[data-op]")) {
      button.onclick = () => control(button.dataset.op);
    }
    $("frame").onchange = (ev) => {
      state.frame = ev.target.value;
      state.panelAt = -Infinity;
      requestAnimationFrame(draw);
    };
    $("dist-apply").onclick = setDisturbance;
    for (const name of ["DIST_KIND", "DIST_MAG"]) $(name).oninput = () => ($(name).dataset.edited = "1");
  }

  async function report(promise) {
    const reply = await promise;
    say(reply.text, !reply.ok);
    return reply;
  }

  function control(op) {
    if (op === "takeoff") {
      const alt = Number($("takeoff-alt").value);
      if (!Number.isFinite(alt)) return say(`takeoff altitude "${$("takeoff-alt").value}" is not a number`, true);
      return report(send("takeoff", { altitude: alt }));
    }
    if (op === "mode") return report(send("mode", { mode: $("mode-select").value }));
    return report(send(op));
  }

  function step(axis) {
    const amplitude = Number($(`amp-${axis}`).value);
    if (!Number.isFinite(amplitude) || $(`amp-${axis}`).value.trim() === "") {
      return say(`${axis} step: "${$(`amp-${axis}`).value}" is not a number`, true);
    }
    return report(send("step", { axis, amplitude, frame: state.frame }));
  }

  async function setDisturbance() {
    const spec = state.hello.settable;
    const kind = checkSetting("DIST_KIND", $("DIST_KIND").value, spec.DIST_KIND);
    const mag = checkSetting("DIST_MAG", $("DIST_MAG").value, spec.DIST_MAG);
    const bad = [kind, mag].find((c) => !c.ok);
    $("dist-msg").textContent = bad ? bad.error : "";
    if (bad) return;
    await report(send("set", { name: "DIST_MAG", value: mag.value }));
    await report(send("set", { name: "DIST_KIND", value: kind.value }));
    for (const name of ["DIST_KIND", "DIST_MAG"]) delete $(name).dataset.edited;
  }

  function start() {
    buildPlots();
    buildControls();
    connect();
  }

  return { checkSetting, toFrame, trimWindow, appendRows, state, start, send };
})();

window.QuadView = QuadView;
window.addEventListener("load", QuadView.start);
