// camcal live: the page. One WebSocket brings the frames (binary: a JSON header, then the
// JPEG) and the state (JSON text); every frame drawn is acknowledged, and the server sends a
// camera's next frame only then, so a slow page gets fewer frames, never late ones.
"use strict";

const $ = (id) => document.getElementById(id);
const views = [];          // per kept view: [[camera, hull], ...], pixels
let state = null;          // the latest state message
let names = [];            // the cameras, in the rig's order
const cams = {};           // camera -> {canvas, ctx, cover, cctx, cue, size, frame}
let lastNumber = null;     // the first camera's frame number shown
const drawTimes = [];      // when the first camera's frames were drawn (this page's rate)
let ws = null;

function connect() {
  ws = new WebSocket(`${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/ws`);
  ws.binaryType = "arraybuffer";
  ws.onmessage = (ev) => {
    if (typeof ev.data === "string") {
      const m = JSON.parse(ev.data);
      if (m.type === "state") onState(m);
      else if (m.type === "hulls") { views.push(...m.hulls); drawCoverages(); }
    } else {
      onFrame(ev.data);
    }
  };
  ws.onclose = () => setStatus("disconnected", "disconnected: camcal live stopped");
}

// --- the cameras' pictures and coverage maps: the first uses the page's own elements ------
function setCameras(list) {
  const key = list.map((c) => `${c.name}:${c.image_size}`).join(",");
  if (key === setCameras.key) return;
  setCameras.key = key;
  names = list.map((c) => c.name);
  const several = list.length > 1;
  list.forEach((c, i) => {
    let cam = cams[c.name];
    if (!cam) {
      let stage, canvas, cover;
      if (i === 0) {
        stage = document.querySelector("#pictures .stage");
        canvas = $("picture");
        cover = $("coverage");
      } else {
        stage = document.createElement("div");
        stage.className = "stage";
        canvas = document.createElement("canvas");
        canvas.id = `picture-${i}`;
        const cue = document.createElement("div");
        cue.className = "cue"; cue.hidden = true; cue.textContent = $("cue").textContent;
        stage.append(canvas, cue);
        $("pictures").append(stage);
        cover = document.createElement("canvas");
        cover.id = `coverage-${i}`;
        $("coverages").append(cover);
      }
      stage.dataset.camera = c.name;
      canvas.dataset.camera = c.name;
      cover.dataset.camera = c.name;
      if (several && !stage.querySelector(".name")) {
        const label = document.createElement("span");
        label.className = "name"; label.textContent = c.name;
        stage.append(label);
      }
      cam = cams[c.name] = { canvas, ctx: canvas.getContext("2d"), cover,
                             cctx: cover.getContext("2d"), cue: stage.querySelector(".cue"),
                             size: null, frame: null };
    }
    const [w, h] = c.image_size;
    if (!cam.size || cam.size[0] !== w || cam.size[1] !== h) {
      cam.size = [w, h];
      cam.canvas.width = w; cam.canvas.height = h;
      cam.cover.width = 320; cam.cover.height = Math.round((h * 320) / w);
    }
  });
  drawCoverages();
}

async function onFrame(buf) {
  const n = new DataView(buf).getUint32(0);
  const head = JSON.parse(new TextDecoder().decode(new Uint8Array(buf, 4, n)));
  const blob = new Blob([new Uint8Array(buf, 4 + n)], { type: "image/jpeg" });
  const cam = cams[head.camera];
  let bmp;
  try {
    bmp = await createImageBitmap(blob);
  } catch (e) {
    ws.send(JSON.stringify({ ack: head.seq }));
    return;
  }
  if (!cam) { bmp.close(); ws.send(JSON.stringify({ ack: head.seq })); return; }
  if (cam.frame) cam.frame.bmp.close();
  cam.frame = { bmp, head };
  drawPicture(head.camera);
  ws.send(JSON.stringify({ ack: head.seq }));
  if (head.camera === names[0]) {
    lastNumber = head.number;
    const now = performance.now();
    drawTimes.push(now);
    while (drawTimes.length && now - drawTimes[0] > 3000) drawTimes.shift();
  }
}

function suggestions() {
  return state && state.progress && state.progress.suggestions ? state.progress.suggestions : [];
}

function outlineOf(s, name) {
  if (s.outlines && Object.keys(s.outlines).length) return s.outlines[name] || null;
  return name === names[0] ? s.outline : null;
}

function polygon(ctx, pts, k) {
  ctx.beginPath();
  pts.forEach(([u, v], i) => {
    const x = (u + 0.5) * k, y = (v + 0.5) * k;
    if (i === 0) ctx.moveTo(x, y); else ctx.lineTo(x, y);
  });
  ctx.closePath();
}

function drawPicture(name) {
  const cam = cams[name];
  if (!cam || !cam.frame) return;
  const { bmp, head } = cam.frame;
  const ctx = cam.ctx;
  const [w, h] = cam.size;
  const lw = Math.max(1.5, w / 400);
  ctx.drawImage(bmp, 0, 0, w, h);
  // the suggested poses: the next one bold (green when the board is near it), then the others
  const sugg = suggestions().slice(0, 3);
  const near = head.near && head.near.near;
  for (let j = sugg.length - 1; j >= 0; j--) {
    const o = outlineOf(sugg[j], name);
    if (!o) continue;
    ctx.save();
    ctx.setLineDash(j === 0 ? [6 * lw, 4 * lw] : [3 * lw, 5 * lw]);
    ctx.lineWidth = j === 0 ? 2.5 * lw : lw;
    ctx.strokeStyle = j === 0 ? (near ? "#40c057" : "#ff922b") : "rgba(255,146,43,0.55)";
    polygon(ctx, o, 1);
    ctx.stroke();
    ctx.restore();
  }
  // the corners found, joined in their order as OpenCV draws them
  if (head.corners && head.corners.length) {
    ctx.save();
    ctx.lineWidth = lw;
    ctx.strokeStyle = "rgba(0,200,255,0.9)";
    ctx.beginPath();
    head.corners.forEach(([u, v], i) => {
      if (i === 0) ctx.moveTo(u + 0.5, v + 0.5); else ctx.lineTo(u + 0.5, v + 0.5);
    });
    ctx.stroke();
    ctx.fillStyle = "#ff3b7f";
    for (const [u, v] of head.corners) {
      ctx.beginPath();
      ctx.arc(u + 0.5, v + 0.5, 2 * lw, 0, 2 * Math.PI);
      ctx.fill();
    }
    ctx.restore();
  }
  const first = sugg.length ? outlineOf(sugg[0], name) : null;
  cam.canvas.dataset.corners = head.corners ? head.corners.length : 0;
  cam.canvas.dataset.frame = head.number;
  cam.canvas.dataset.outline = first ? first.length : 0;
  if (cam.cue) cam.cue.hidden = !near;
  if (name === names[0]) {
    const bar = $("near");
    bar.style.width = head.near ? `${Math.round(100 * head.near.score)}%` : "0";
    bar.classList.toggle("near", !!near);
  }
}

function drawCoverage(name) {
  const cam = cams[name];
  const ctx = cam.cctx, cv = cam.cover;
  const k = cv.width / cam.size[0];
  ctx.clearRect(0, 0, cv.width, cv.height);
  ctx.strokeStyle = "#e3e6ea";
  ctx.lineWidth = 1;
  for (let i = 1; i < 8; i++) {
    const x = Math.round((i * cv.width) / 8) + 0.5;
    const y = Math.round((i * cv.height) / 8) + 0.5;
    ctx.beginPath(); ctx.moveTo(x, 0); ctx.lineTo(x, cv.height); ctx.stroke();
    ctx.beginPath(); ctx.moveTo(0, y); ctx.lineTo(cv.width, y); ctx.stroke();
  }
  const mine = (v) => v.filter(([c]) => c === name).map(([, hl]) => hl);
  ctx.fillStyle = "rgba(34,139,230,0.16)";
  let count = 0;
  for (const v of views) for (const hl of mine(v)) { polygon(ctx, hl, k); ctx.fill(); count++; }
  const chosen = state && state.progress ? state.progress.chosen : [];
  ctx.strokeStyle = "rgba(24,100,171,0.9)";
  for (const i of chosen) {
    for (const hl of views[i] ? mine(views[i]) : []) { polygon(ctx, hl, k); ctx.stroke(); }
  }
  ctx.save();
  ctx.setLineDash([4, 3]);
  ctx.strokeStyle = "#e8590c";
  ctx.lineWidth = 1.5;
  for (const s of suggestions().slice(0, 3)) {
    const o = outlineOf(s, name);
    if (o) { polygon(ctx, o, k); ctx.stroke(); }
  }
  ctx.restore();
  cv.dataset.hulls = count;
}

function drawCoverages() {
  for (const name of names) if (cams[name] && cams[name].size) drawCoverage(name);
}

function setStatus(kind, text) {
  const el = $("status");
  el.dataset.status = kind;
  el.textContent = text;
}

function fmt(v, digits = 3) {
  if (v === null || v === undefined) return "\u2013";
  return Number(v).toPrecision(digits);
}

function onState(m) {
  if (!m.image_size) {  // the server could not build its state: say why, keep the rest
    $("message").textContent = (m.errors || []).join("; ");
    $("message").className = "message error";
    return;
  }
  state = m;
  setCameras(m.cameras);
  $("source").textContent = `${m.source} \u00b7 ${m.target} \u00b7 ${m.model}`;
  if (m.ended) setStatus("ended", `${m.ended}; the views are kept`);
  else if (m.calibrating) setStatus("calibrating", "calibrating\u2026");
  else setStatus("live", "live");
  $("n-frames").textContent = m.frames;
  $("n-boards").textContent = m.boards;
  $("n-candidates").textContent = m.candidates;
  $("n-views").textContent = m.views;
  $("skipped").textContent = m.triage_skipped;
  const p = m.progress;
  $("worst").textContent = p && p.worst_px !== null ? `${fmt(p.worst_px)} px` : "\u2013";
  const en = $("enough");
  if (p && p.worst_px !== null) {
    en.textContent = p.is_enough ? `enough (below ${fmt(p.enough_px, 2)} px)`
      : `target ${fmt(p.enough_px, 2)} px`;
    en.classList.toggle("ok", p.is_enough);
  } else {
    en.textContent = p && p.message ? p.message : "";
    en.classList.remove("ok");
  }
  const sugg = suggestions();
  $("next").textContent = sugg.length
    ? `Next: ${sugg[0].description} (worst case \u2192 ${fmt(sugg[0].predicted_px)} px).`
    : (p && p.message ? p.message : "Move the board through the picture.");
  const btn = $("calibrate");
  btn.disabled = !!m.calibrating;
  btn.textContent = m.calibrating ? "Calibrating\u2026" : "Calibrate";
  const msg = $("message");
  if (m.calibration_error) {
    msg.textContent = `Calibration failed: ${m.calibration_error}`;
    msg.className = "message error";
  } else if (m.errors && m.errors.length) {
    msg.textContent = m.errors.join("; ");
    msg.className = "message error";
  }
  if (m.summary) {
    showSummary(m.summary);
    if (!m.calibrating && msg.textContent.startsWith("Calibrating")) {
      msg.textContent = `Calibrated from ${m.summary.n_views} views in ${m.summary.seconds} s.`;
    }
  }
  if (m.you) window.camcalClient = m.you;
  const me = (m.clients || []).find((c) => c.id === window.camcalClient);
  if (me) {
    $("fps").textContent = me.fps === null ? "\u2013" : me.fps;
    $("delay").textContent = me.delay_ms === null ? "\u2013" : Math.round(me.delay_ms);
  }
  drawCoverages();
  for (const name of names) drawPicture(name);
}

function paramTable(c, first, several) {
  const table = document.createElement("table");
  if (first) table.id = "params";
  table.dataset.camera = c.name;
  if (several) {
    const cap = document.createElement("caption");
    cap.textContent = `${c.name} (${c.model}, ${c.image_size[0]}x${c.image_size[1]})`;
    table.append(cap);
  }
  const head = document.createElement("thead");
  head.innerHTML = "<tr><th>parameter</th><th>value</th><th>\u00b1 1\u03c3</th></tr>";
  const body = document.createElement("tbody");
  for (const q of c.params) {
    const tr = document.createElement("tr");
    tr.dataset.param = q.name;
    for (const t of [q.name, Number(q.value).toPrecision(7),
                     q.std === null ? "fixed" : Number(q.std).toPrecision(2)]) {
      const td = document.createElement("td"); td.textContent = t; tr.appendChild(td);
    }
    body.append(tr);
  }
  table.append(head, body);
  return table;
}

function showSummary(s) {
  $("result").hidden = false;
  const rms = $("rms");
  rms.textContent = Number(s.rms_px).toFixed(4);
  rms.dataset.value = s.rms_px;
  $("result-views").textContent = s.n_views;
  $("result-model").textContent = s.model;
  const several = s.cameras.length > 1;
  $("tables").replaceChildren(...s.cameras.map((c, i) => paramTable(c, i === 0, several)));
  $("warnings").replaceChildren(...s.warnings.map((w) => {
    const li = document.createElement("li"); li.textContent = w; return li;
  }));
  const files = $("files");
  files.replaceChildren();
  if (s.camera_file) {
    const a = document.createElement("a");
    a.href = "/camera"; a.textContent = s.camera_file; a.download = "";
    files.append(several ? "Rig file: " : "Camera file: ", a, ". ");
  }
  if (s.report_file) {
    const a = document.createElement("a");
    a.href = "/report"; a.id = "report-link"; a.target = "_blank"; a.textContent = "the report";
    files.append("Open ", a, ".");
  }
}

async function post(path, body) {
  const r = await fetch(path, { method: "POST", headers: { "Content-Type": "application/json" },
                                body: JSON.stringify(body || {}) });
  return [r.status, await r.json()];
}

$("calibrate").addEventListener("click", async (ev) => {
  ev.currentTarget.blur();  // the space bar keeps a frame; it must not press this again
  const msg = $("message");
  msg.className = "message";
  msg.textContent = "Calibrating from the views kept\u2026";
  const [status, r] = await post("/calibrate");
  if (status !== 202) { msg.textContent = r.error; }
});

async function keep() {
  const [, r] = await post("/keep", { frame: lastNumber });
  const msg = $("message");
  msg.className = "message";
  msg.textContent = r.message;
}
$("keep").addEventListener("click", (ev) => { ev.currentTarget.blur(); keep(); });
document.addEventListener("keydown", (ev) => {
  if (ev.code === "Space" && !ev.repeat && ev.target.tagName !== "INPUT") {
    ev.preventDefault();
    keep();
  }
});

setInterval(() => {
  // this page's own drawing rate, while the server's figure is not yet there
  if (drawTimes.length > 1 && $("fps").textContent === "\u2013") {
    const span = (drawTimes[drawTimes.length - 1] - drawTimes[0]) / 1000;
    if (span > 0.5) $("fps").textContent = ((drawTimes.length - 1) / span).toFixed(1);
  }
}, 1000);

connect();
