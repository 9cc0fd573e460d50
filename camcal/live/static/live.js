// camcal live: the page. One WebSocket brings the frames (binary: a JSON header, then the
// JPEG) and the state (JSON text); every frame drawn is acknowledged, and the server sends the
// next one only then, so a slow page gets fewer frames, never late ones.
"use strict";

const $ = (id) => document.getElementById(id);
const picture = $("picture");
const pctx = picture.getContext("2d");
const coverage = $("coverage");
const cctx = coverage.getContext("2d");
const hulls = [];          // every kept view's convex hull, pixels
let state = null;          // the latest state message
let lastNumber = null;     // the frame number shown
let lastFrame = null;      // {bmp, head} of the frame shown, to redraw on new guidance
let size = [640, 480];
const drawTimes = [];      // when frames were drawn (this page's own frame rate)
let ws = null;

function connect() {
  ws = new WebSocket(`${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/ws`);
  ws.binaryType = "arraybuffer";
  ws.onmessage = (ev) => {
    if (typeof ev.data === "string") {
      const m = JSON.parse(ev.data);
      if (m.type === "state") onState(m);
      else if (m.type === "hulls") { hulls.push(...m.hulls); drawCoverage(); }
    } else {
      onFrame(ev.data);
    }
  };
  ws.onclose = () => setStatus("disconnected", "disconnected: camcal live stopped");
}

async function onFrame(buf) {
  const n = new DataView(buf).getUint32(0);
  const head = JSON.parse(new TextDecoder().decode(new Uint8Array(buf, 4, n)));
  const blob = new Blob([new Uint8Array(buf, 4 + n)], { type: "image/jpeg" });
  let bmp;
  try {
    bmp = await createImageBitmap(blob);
  } catch (e) {
    ws.send(JSON.stringify({ ack: head.seq }));
    return;
  }
  if (lastFrame) lastFrame.bmp.close();
  lastFrame = { bmp, head };
  drawPicture();
  lastNumber = head.number;
  ws.send(JSON.stringify({ ack: head.seq }));
  const now = performance.now();
  drawTimes.push(now);
  while (drawTimes.length && now - drawTimes[0] > 3000) drawTimes.shift();
}

function setSize(w, h) {
  if (size[0] === w && size[1] === h && picture.width === w) return;
  size = [w, h];
  picture.width = w; picture.height = h;
  const k = 320 / w;
  coverage.width = 320; coverage.height = Math.round(h * k);
  drawCoverage();
}

function suggestions() {
  return state && state.progress && state.progress.suggestions ? state.progress.suggestions : [];
}

function polygon(ctx, pts, k) {
  ctx.beginPath();
  pts.forEach(([u, v], i) => {
    const x = (u + 0.5) * k, y = (v + 0.5) * k;
    if (i === 0) ctx.moveTo(x, y); else ctx.lineTo(x, y);
  });
  ctx.closePath();
}

function drawPicture() {
  if (!lastFrame) return;
  const { bmp, head } = lastFrame;
  const [w, h] = size;
  const lw = Math.max(1.5, w / 400);
  pctx.drawImage(bmp, 0, 0, w, h);
  // the suggested poses: the next one bold (green when the board is near it), then the others
  const sugg = suggestions();
  const near = head.near && head.near.near;
  sugg.slice(0, 3).reverse().forEach((s, j) => {
    const first = j === Math.min(sugg.length, 3) - 1;
    pctx.save();
    pctx.setLineDash(first ? [6 * lw, 4 * lw] : [3 * lw, 5 * lw]);
    pctx.lineWidth = first ? 2.5 * lw : lw;
    pctx.strokeStyle = first ? (near ? "#40c057" : "#ff922b") : "rgba(255,146,43,0.55)";
    polygon(pctx, s.outline, 1);
    pctx.stroke();
    pctx.restore();
  });
  // the corners found, joined row by row as OpenCV draws them
  if (head.corners && head.corners.length) {
    pctx.save();
    pctx.lineWidth = lw;
    pctx.strokeStyle = "rgba(0,200,255,0.9)";
    pctx.beginPath();
    head.corners.forEach(([u, v], i) => {
      if (i === 0) pctx.moveTo(u + 0.5, v + 0.5); else pctx.lineTo(u + 0.5, v + 0.5);
    });
    pctx.stroke();
    pctx.fillStyle = "#ff3b7f";
    for (const [u, v] of head.corners) {
      pctx.beginPath();
      pctx.arc(u + 0.5, v + 0.5, 2 * lw, 0, 2 * Math.PI);
      pctx.fill();
    }
    pctx.restore();
  }
  picture.dataset.corners = head.corners ? head.corners.length : 0;
  picture.dataset.frame = head.number;
  picture.dataset.outline = sugg.length ? sugg[0].outline.length : 0;
  const cue = $("cue");
  cue.hidden = !near;
  const bar = $("near");
  bar.style.width = head.near ? `${Math.round(100 * head.near.score)}%` : "0";
  bar.classList.toggle("near", !!near);
}

function drawCoverage() {
  const k = coverage.width / size[0];
  cctx.clearRect(0, 0, coverage.width, coverage.height);
  cctx.strokeStyle = "#e3e6ea";
  cctx.lineWidth = 1;
  for (let i = 1; i < 8; i++) {
    const x = Math.round((i * coverage.width) / 8) + 0.5;
    const y = Math.round((i * coverage.height) / 8) + 0.5;
    cctx.beginPath(); cctx.moveTo(x, 0); cctx.lineTo(x, coverage.height); cctx.stroke();
    cctx.beginPath(); cctx.moveTo(0, y); cctx.lineTo(coverage.width, y); cctx.stroke();
  }
  cctx.fillStyle = "rgba(34,139,230,0.16)";
  for (const hl of hulls) { polygon(cctx, hl, k); cctx.fill(); }
  const chosen = state && state.progress ? state.progress.chosen : [];
  cctx.strokeStyle = "rgba(24,100,171,0.9)";
  cctx.lineWidth = 1;
  for (const i of chosen) if (hulls[i]) { polygon(cctx, hulls[i], k); cctx.stroke(); }
  cctx.save();
  cctx.setLineDash([4, 3]);
  cctx.strokeStyle = "#e8590c";
  cctx.lineWidth = 1.5;
  for (const s of suggestions().slice(0, 3)) { polygon(cctx, s.outline, k); cctx.stroke(); }
  cctx.restore();
  coverage.dataset.hulls = hulls.length;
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
  setSize(m.image_size[0], m.image_size[1]);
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
  if (m.calibration_error) { msg.textContent = `Calibration failed: ${m.calibration_error}`; msg.className = "message error"; }
  else if (m.errors && m.errors.length) { msg.textContent = m.errors.join("; "); msg.className = "message error"; }
  if (m.summary) {
    showSummary(m.summary);
    if (!m.calibrating && msg.textContent.startsWith("Calibrating")) {
      msg.textContent = `Calibrated from ${m.summary.n_views} views in ${m.summary.seconds} s.`;
    }
  }
  const me = (m.clients || []).find((c) => c.id === (window.camcalClient || m.you));
  if (m.you) window.camcalClient = m.you;
  if (me) {
    $("fps").textContent = me.fps === null ? "\u2013" : me.fps;
    $("delay").textContent = me.delay_ms === null ? "\u2013" : Math.round(me.delay_ms);
  }
  drawCoverage();
  drawPicture();
}

function showSummary(s) {
  $("result").hidden = false;
  const rms = $("rms");
  rms.textContent = Number(s.rms_px).toFixed(4);
  rms.dataset.value = s.rms_px;
  $("result-views").textContent = s.n_views;
  $("result-model").textContent = s.model;
  const body = $("params").querySelector("tbody");
  body.replaceChildren(...s.params.map((q) => {
    const tr = document.createElement("tr");
    tr.dataset.param = q.name;
    for (const t of [q.name, Number(q.value).toPrecision(7),
                     q.std === null ? "fixed" : Number(q.std).toPrecision(2)]) {
      const td = document.createElement("td"); td.textContent = t; tr.appendChild(td);
    }
    return tr;
  }));
  $("warnings").replaceChildren(...s.warnings.map((w) => {
    const li = document.createElement("li"); li.textContent = w; return li;
  }));
  const files = $("files");
  files.replaceChildren();
  if (s.camera_file) {
    const a = document.createElement("a");
    a.href = "/camera"; a.textContent = s.camera_file; a.download = "";
    files.append("Camera file: ", a, ". ");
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
