// v2c-data review page. Plain JavaScript, no build step, no third-party code.
// Every piece of user text reaches the page through textContent (or new Option(text)),
// never innerHTML, and the server's CSP forbids inline script: markup in a command,
// reason or comment shows as text and never runs.
"use strict";

const $ = (id) => document.getElementById(id);
const SPEEDS = [0.25, 0.5, 0.75, 1, 1.25, 1.5, 2, 3, 4];
const NUDGE_SAVE_MS = 500;   // a run of Alt+arrow nudges is saved as one batch
const KEYS = [
  ["Space", "play / pause"],
  ["← / →", "previous / next frame"],
  ["Shift+← / Shift+→", "10 frames back / forward"],
  ["Home / End", "jump to the clip's first / last frame"],
  ["[", "set the clip start at the current frame"],
  ["]", "set the clip end at the current frame (it becomes the last frame)"],
  ["B", "select the other boundary (start / end)"],
  ["Alt+← / Alt+→", "nudge the selected boundary by one frame"],
  ["L", "loop the clip with its context"],
  ["- / +", "slower / faster (0.25× – 4×)"],
  ["Tab / Shift+Tab", "next / previous clip of the same video"],
  ["J / K", "next / previous item in the queue"],
  ["A / R", "accept / reject the clip"],
  ["E or Enter", "edit the command (Enter saves, Esc leaves)"],
  ["O", "override the action"],
  ["W", "write why (the reason logged with the next edit)"],
  ["C", "comment (Enter saves)"],
  ["U", "undo the last batch of this clip"],
  ["F", "the queue and filter menus (Tab moves between them, Esc goes back)"],
  ["[ / ] on a gap", "mark the start / end of a new clip at the current frame"],
  ["N", "on a gap: type the new clip's command (Enter creates the clip)"],
  ["drag on a timeline", "on a gap: mark a new clip from the frame pressed to the frame released ([ ] N)"],
  ["S", "split the clip at the current frame"],
  ["M", "merge the clip with the next clip of the video"],
  ["Delete", "delete the clip (asks once)"],
  ["G", "the next gap of the video (frames no clip covers)"],
  ["?", "this list"],
];

const S = {
  session: null,
  queue: { spec: "", ids: [], pos: -1 },
  view: null,          // the server's clip view
  bases: {},           // clip id -> the dataset version the page last read that clip at
  preview: null,       // sidecar: frames[], pts[], url
  pi: 0,               // preview index the page wants / shows
  shown: null,         // source frame really on screen (from the video's own timestamps)
  selected: "start",
  loop: false,
  speed: 3,
  nudge: null,         // {start, end, timer}
  openedAt: null,      // performance.now() when a clip was asked for (first-frame timing)
  swapping: false,     // a new preview file is loading
  swapTarget: null,    // the source frame to show once it has
  timings: [],
  loadToken: 0,
  undo: null,          // what U would undo (the history's undo: batch, command, undoable, why)
  mark: { start: null, end: null },  // a new clip marked on a gap ([ and ])
  vocab: null,         // the dataset's words for completion
};
window.__v2c = S;  // for the browser tests and the benchmark (read only)

// ---------------------------------------------------------------- server calls
async function api(method, path, body) {
  const opt = { method, headers: {}, credentials: "same-origin", cache: "no-store" };
  if (body !== undefined) {
    opt.headers["Content-Type"] = "application/json";
    opt.body = JSON.stringify(body);
  }
  if (S.session && S.session.csrf) opt.headers["X-CSRF-Token"] = S.session.csrf;  // team server
  const r = await fetch(path, opt);
  if (r.status === 401 && S.session && S.session.team) { toLogin(); }
  let data = null;
  try { data = await r.json(); } catch (_) { data = null; }
  if (!r.ok) {
    const e = new Error((data && data.error) || `${r.status} ${r.statusText}`);
    e.status = r.status; e.data = data;
    throw e;
  }
  return data;
}

function showError(msg) {
  const el = $("error");
  el.textContent = msg;
  el.hidden = !msg;
}

function setSave(text) { $("t-save").textContent = text; }

// ---------------------------------------------------------------- queue and filters
const FACETS = ["action", "verb", "person", "camera", "activity"];
// Fields that follow from another change; the history lists them by name only.
const DERIVED = new Set(["verb", "action_id", "pos_tags", "clip_reason", "clip_status", "reviewer"]);

function fillSelect(sel, options, value) {
  sel.replaceChildren();
  for (const [val, text] of options) sel.add(new Option(text, val));
  sel.value = value;
  if (sel.value !== value) sel.value = options.length ? options[0][0] : "";
}

function parseSpec(spec) {
  const out = {};
  for (const part of (spec || "").split(",")) {
    const i = part.indexOf(":");
    if (i > 0) out[part.slice(0, i)] = part.slice(i + 1);
    else if (part) out.status = part;
  }
  return out;
}

function buildSpec() {
  const parts = [];
  const st = $("queue-status").value;
  if (st) parts.push(st);
  for (const f of FACETS) { const v = $(`f-${f}`).value; if (v) parts.push(`${f}:${v}`); }
  const since = $("f-since").value;
  if (since) parts.push(`since:${since}`);
  return parts.join(",");
}

function renderFilters(q) {
  const spec = parseSpec(q.spec);
  const sc = Object.fromEntries(q.facets.status || []);
  const qopts = q.queues.map(([val, label]) => [val, `${label} (${q.queue_counts[val] ?? 0})`]);
  fillSelect($("queue-status"), qopts, q.menu || spec.status || "all");
  for (const f of FACETS) {
    const counts = q.facets[f] || [];
    fillSelect($(`f-${f}`), [["", "any"], ...counts.map(([v, n]) => [v, `${v} (${n})`])], spec[f] || "");
  }
  fillSelect($("f-since"), [["", "—"], ...q.tags.map((t) => [t, t])], spec.since || "");
  const c = Object.entries(sc).map(([k, n]) => `${k} ${n}`).join(" · ");
  $("counts").textContent = `${q.ids.length} in queue · ${c}`;
}

async function loadQueue(spec, wantClip) {
  const q = await api("GET", `/api/queue?spec=${encodeURIComponent(spec)}`);
  S.queue = { spec: q.spec, ids: q.ids, pos: -1, gaps: q.gaps || null };
  renderFilters(q);
  let pos = wantClip ? q.ids.indexOf(wantClip) : -1;
  if (pos < 0) {
    const saved = Number(localStorage.getItem(`v2c-pos:${q.spec}`) || 0);
    pos = Math.min(Math.max(saved, 0), q.ids.length - 1);
  }
  S.queue.pos = pos;
  if (wantClip && q.ids.indexOf(wantClip) < 0) return wantClip;  // open it anyway, off-queue
  return q.ids[pos] || null;
}

async function refreshCounts() {
  try {
    const q = await api("GET", `/api/queue?spec=${encodeURIComponent(S.queue.spec)}`);
    if (q.spec === S.queue.spec) { S.queue.gaps = q.gaps || null; mergeQueue(q.ids); }
    renderFilters(q);
    renderQueuePos();
  } catch (_) { /* counts are a convenience; the next queue load shows them */ }
}

// The queue after a write: a clip that left it (accepted, say) is shown off-queue, and J / K
// go on from where it was, so header, menu and position count the same clips.
function mergeQueue(fresh) {
  const q = S.queue, cur = viewKey();
  const at = cur ? q.ids.indexOf(cur) : -1;
  if (cur && at >= 0 && fresh.indexOf(cur) < 0) {
    const index = new Map(fresh.map((id, k) => [id, k]));
    const next = q.ids.slice(at + 1).find((id) => index.has(id));
    q.pos = next === undefined ? fresh.length : index.get(next);
  }
  q.ids = fresh;
}

function renderQueuePos() {
  const q = S.queue;
  const inq = S.view ? q.ids.indexOf(viewKey()) : -1;
  if (inq >= 0) q.pos = inq;
  const el = $("queue-pos");
  el.dataset.inQueue = inq >= 0 ? "1" : "0";
  if (inq >= 0) el.textContent = `${inq + 1} / ${q.ids.length}`;
  else if (S.view) el.textContent = `not in this queue (${S.view.review.status}) · ${q.ids.length} in queue`;
  else el.textContent = q.ids.length ? `${q.ids.length} in queue` : "queue empty";
}

function rememberPosition() {
  if (!S.view) return;
  const h = S.view.gap ? new URLSearchParams({ video: S.view.clip.video_id, frame: String(S.shown ?? S.view.clip.start_frame), q: S.queue.spec })
    : new URLSearchParams({ q: S.queue.spec, clip: S.view.clip.clip_id });
  history.replaceState(null, "", `#${h.toString()}`);
  localStorage.setItem(`v2c-pos:${S.queue.spec}`, String(Math.max(S.queue.pos, 0)));
}

// ---------------------------------------------------------------- opening a clip
async function openClip(clipId, { keepFrame = false } = {}) {
  if (!clipId) { renderEmpty(); return; }
  const token = ++S.loadToken;
  S.openedAt = performance.now();
  flushNudge();
  const view = await api("GET", `/api/clip/${encodeURIComponent(clipId)}`);
  if (token !== S.loadToken) return;
  const keep = keepFrame && S.shown;
  S.view = view; S.bases[clipId] = view.version;
  $("stale").hidden = true; showError("");
  follow(view.clip.video_id);
  renderClip();
  renderQueuePos();
  rememberPosition();
  showModel(clipId, token);
  await loadPreview(view, token, keep ? S.shown : view.clip.start_frame);
  loadHistory();
  api("POST", "/api/prefetch", { clip_ids: prefetchIds() }).catch(() => {});
}

function prefetchIds() {
  const q = S.queue, out = [];
  if (q.pos >= 0) for (const d of [1, -1, 2]) { const id = q.ids[q.pos + d]; if (id) out.push(id); }
  const nb = neighbour(1), pb = neighbour(-1);
  if (nb) out.push(nb); if (pb) out.push(pb);
  return out;
}

// Load a clip's preview and show ``frame`` (null: the frame on screen now, e.g. after a
// boundary edit asked for a preview of another range). Keys pressed while the new file
// loads move a target frame, applied once it can be shown.
async function loadPreview(view, token, frame) {
  const v = $("video");
  $("loading").hidden = false;
  let p;
  try {
    p = view.preview || await api("GET", `/api/preview/${encodeURIComponent(view.clip.clip_id)}`);
  } catch (e) {
    $("loading").hidden = true;
    showError(`preview: ${e.message}`);
    return;
  }
  if (token !== S.loadToken) return;
  if (v.getAttribute("src") !== p.url) {
    S.swapTarget = frame ?? S.shown ?? view.clip.start_frame;
    S.swapping = true;
    $("frame-no").textContent = "…";
    $("frame-no").dataset.frame = "";
    v.src = p.url;
    v.playbackRate = SPEEDS[S.speed];
    await new Promise((res) => {
      const done = () => { v.removeEventListener("loadeddata", done); v.removeEventListener("error", done); res(); };
      v.addEventListener("loadeddata", done); v.addEventListener("error", done);
    });
    S.swapping = false;
    if (token !== S.loadToken) return;
    frame = S.swapTarget;
  }
  S.preview = p;
  S.shown = null;
  $("loading").hidden = true;
  seekIndex(nearestIndex(frame ?? view.clip.start_frame));
  drawTimelines();
}

function renderEmpty() {
  S.view = null;
  for (const id of ["s-clip", "s-video", "s-command", "s-action"]) $(id).textContent = "—";
  $("s-status").textContent = "queue empty";
  $("queue-pos").textContent = "queue empty";
}

// ---------------------------------------------------------------- rendering
function renderClip() {
  const c = S.view.clip, r = S.view.review;
  $("s-clip").textContent = c.clip_id;
  $("s-video").textContent = c.video_id;
  $("s-command").textContent = c.command;
  $("s-action").textContent = c.action ?? "(not tagged)";
  const st = $("s-status");
  st.textContent = r.status;
  st.className = `v badge st-${r.status}`;
  $("t-range-kind").textContent = S.view.gap ? "gap" : "clip";
  $("t-range").textContent = `${c.start_frame}–${c.end_frame - 1} (end ${c.end_frame} excl., ${c.end_frame - c.start_frame} frames)`;
  renderSelected();
  const cmd = $("command");
  if (document.activeElement !== cmd) cmd.value = c.command;
  const opts = [["", "(implied by the command)"], ...S.session.actions.map((a) => [a, a])];
  fillSelect($("action-override"), opts, "");
  $("implied").textContent = "…";
  $("implied-note").textContent = "";
  impliedLater(0);
  $("comment").value = r.comment ?? "";
  const info = $("review-info");
  info.replaceChildren();
  const lines = [
    `status: ${r.status}${r.reviewer ? ` by ${r.reviewer}` : ""}`,
    `comment: ${r.comment || "—"}`,
    `split: ${c.split ?? "—"} · verb: ${c.verb ?? "—"}`,
    `dataset version ${S.view.version}`,
  ];
  for (const t of S.view.flags || []) lines.push(`validate: ${t}`);
  for (const t of lines) { const d = document.createElement("div"); d.textContent = t; info.append(d); }
  applyClipRole();
  renderGapButtons();
}

// On a gap there is no clip to accept, reject or undo: those buttons are disabled, and the
// style sheet hides them while body[data-gap] is "1" (roles hide them with the hidden attribute).
function renderGapButtons() {
  const gap = Boolean(S.view && S.view.gap);
  document.body.dataset.gap = gap ? "1" : "0";
  for (const id of ["btn-accept", "btn-reject"]) $(id).disabled = gap;
  if (gap) { $("btn-undo").disabled = true; $("btn-undo").title = "no clip here: nothing to undo"; }
}

function renderSelected() {
  const c = S.view.clip;
  if (S.view.gap) {  // no clip to select the edges of: the marks of the clip to create
    const m = S.mark || { start: null, end: null };
    $("t-selected").textContent = m.start === null && m.end === null ? "nothing yet: [ and ] mark a new clip"
      : `new clip (first frame ${m.start ?? "?"}, last ${m.end === null ? "?" : m.end - 1})`;
    return;
  }
  const f = S.selected === "start" ? c.start_frame : c.end_frame - 1;
  $("t-selected").textContent = `${S.selected} (${S.selected === "start" ? "first" : "last"} frame ${f})`;
}

function renderFrame() {
  const p = S.preview;
  if (!p || S.shown === null) return;
  const c = S.view.clip;
  $("frame-no").textContent = String(S.shown);
  $("frame-no").dataset.frame = String(S.shown);
  const where = S.shown < c.start_frame ? "before clip" : S.shown >= c.end_frame ? "after clip" : "";
  $("frame-where").textContent = where;
  $("s-frame").textContent = where ? `${S.shown} (${where})` : String(S.shown);
  drawTimelines();
}

// ---------------------------------------------------------------- frame-exact player
function nearestIndex(frame) {
  const fr = S.preview.frames;
  let best = 0;
  for (let i = 0; i < fr.length; i++) if (Math.abs(fr[i] - frame) < Math.abs(fr[best] - frame)) best = i;
  return best;
}

// The preview index presented at media time t: the last frame whose own timestamp is <= t.
function indexAt(t) {
  const pts = S.preview.pts;
  let lo = 0, hi = pts.length - 1;
  while (lo < hi) {
    const mid = (lo + hi + 1) >> 1;
    if (pts[mid] <= t + 0.0005) lo = mid; else hi = mid - 1;
  }
  return lo;
}

// Seek to the middle of a frame's display interval, never to its edge: no rounding can land
// on the neighbour.
function timeOf(i) {
  const pts = S.preview.pts;
  const next = i + 1 < pts.length ? pts[i + 1] : pts[i] + 1 / (S.preview.fps || 15);
  return (pts[i] + next) / 2;
}

function seekIndex(i) {
  const n = S.preview.frames.length;
  S.pi = Math.max(0, Math.min(n - 1, i));
  $("video").currentTime = timeOf(S.pi);
}

function presented(mediaTime) {
  if (!S.preview) return;
  const i = indexAt(mediaTime);
  const v = $("video");
  if (!v.paused) S.pi = i;
  S.shown = S.preview.frames[i];
  if (S.openedAt !== null) {
    S.timings.push({ clip: S.view.clip.clip_id, first_frame_ms: performance.now() - S.openedAt });
    S.openedAt = null;
  }
  renderFrame();
  if (S.loop && !v.paused && i >= S.preview.frames.length - 1) v.currentTime = timeOf(0);
}

function watchFrames() {
  const v = $("video");
  const cb = (_now, meta) => { presented(meta.mediaTime); v.requestVideoFrameCallback(cb); };
  v.requestVideoFrameCallback(cb);
  // A paused seek may present no new frame (the same frame again); read the time then.
  v.addEventListener("seeked", () => { if (v.paused && S.preview) presented(v.currentTime); });
  v.addEventListener("ended", () => { if (S.loop) { v.currentTime = timeOf(0); v.play(); } else renderPlay(); });
  v.addEventListener("play", renderPlay);
  v.addEventListener("pause", renderPlay);
}

function renderPlay() {
  const v = $("video");
  $("t-play").textContent = v.paused ? "paused" : "playing";
}

function step(d) {
  const v = $("video");
  if (S.swapping) { S.swapTarget += d; return; }
  if (!S.preview) return;
  if (!v.paused) v.pause();
  seekIndex(S.pi + d);
}

function togglePlay() {
  const v = $("video");
  if (v.paused) {
    if (S.pi >= S.preview.frames.length - 1) seekIndex(0);
    v.play().catch((e) => showError(`play: ${e.message}`));
  } else {
    v.pause();
    seekIndex(indexAt(v.currentTime));
  }
}

function setSpeed(d) {
  S.speed = Math.max(0, Math.min(SPEEDS.length - 1, S.speed + d));
  $("video").playbackRate = SPEEDS[S.speed];
  $("t-speed").textContent = `${SPEEDS[S.speed]}×`;
}

function toggleLoop() {
  S.loop = !S.loop;
  $("t-loop").className = S.loop ? "on" : "off";
}

function jumpTo(frame) {
  if (S.swapping) { S.swapTarget = frame; return; }
  step(0);
  seekIndex(nearestIndex(frame));
}

// ---------------------------------------------------------------- edits (all through the server's annotate API)
function reasonFor(what) {
  const why = $("why").value.trim();
  return why ? `${what}: ${why}` : `review page: ${what}`;
}

// Writes go out one at a time, in order: each carries the version the page last read of
// that clip, and the next one is sent only after the previous one's answer moved it on.
let writeChain = Promise.resolve();
let pendingWrites = 0;
// Queue one write (``run``: async, sends it and handles its answer): counted as pending
// (body[data-pending]) from now until it is answered, sent after the writes before it.
function chainWrite(run) {
  pendingWrites += 1;
  document.body.dataset.pending = String(pendingWrites);
  setSave("saving…");
  const p = writeChain.then(async () => {
    try {
      return await run();
    } finally {
      pendingWrites -= 1;
      document.body.dataset.pending = String(pendingWrites);
      if (LIVE.deferred) setTimeout(catchUpLive, 0);  // a live change held back while this page wrote
    }
  });
  writeChain = p.catch(() => null);
  return p;
}

function enqueueWrite(clipId, label, send) {
  return chainWrite(async () => {
    const body = send.body();
    body.base_version = S.bases[clipId];
    try {
      const r = await api("POST", `/api/clip/${encodeURIComponent(clipId)}/${send.path}`, body);
      if (r.batch_id) LIVE.own.add(r.batch_id);  // the team server's live update of it is this page's own
      if (r.deleted) { setSave(label(r)); openAt(r.video_id, r.start_frame); return r; }
      S.bases[clipId] = r.view.version;
      if (S.view && S.view.clip.clip_id === clipId) afterWrite(r, label(r));
      else setSave(label(r));
      return r;
    } catch (e) {
      if (S.view && S.view.clip.clip_id === clipId) writeFailed(e, body);
      else showError(`not saved (${clipId}): ${e.message}`);
      return null;
    }
  });
}

function saveEdit(fields, what) {
  if (!S.view) return null;
  const reason = reasonFor(what);
  $("why").value = "";
  return enqueueWrite(S.view.clip.clip_id, (r) => `saved (${what}) → version ${r.version}`,
                      { path: "edit", body: () => ({ reason, ...fields }) });
}

function afterWrite(r, message) {
  const rangeChanged = r.clip.start_frame !== S.view.clip.start_frame || r.clip.end_frame !== S.view.clip.end_frame;
  S.view = r.view;
  renderClip();
  setSave(message);
  showError("");
  $("stale").hidden = true;
  loadHistory();
  refreshCounts();
  // A new preview only when the clip now reaches past the one loaded (its context shrank to nothing).
  const fr = S.preview ? S.preview.frames : null;
  if (rangeChanged && fr && (S.view.clip.start_frame < fr[0] || S.view.clip.end_frame - 1 > fr.at(-1))) {
    loadPreview(S.view, S.loadToken, null);
  } else drawTimelines();
}

function writeFailed(e, body) {
  setSave("not saved");
  if (e.status === 409 && e.data && e.data.stale) showStale(e.data, body);
  else showError(`not saved: ${e.message}`);
}

const BODY_KEY = { start_frame: "start", end_frame: "end" };

function showStale(d, body) {
  $("stale").hidden = false;
  $("stale-text").textContent = d.error;
  const tb = $("stale").querySelector("tbody");
  tb.replaceChildren();
  for (const row of d.conflicts || []) {
    const tr = document.createElement("tr");
    const key = BODY_KEY[row.field] || row.field;
    const saw = "base" in row ? row.base : (row.field in S.view.clip ? S.view.clip[row.field] : S.view.review[row.field]);
    const mine = row.yours ?? body[key];
    const now = row.changed_by ? `${fmt(row.current)} (by ${row.changed_by})` : fmt(row.current);
    for (const t of [row.field, fmt(saw), now, fmt(mine)]) {
      const td = document.createElement("td"); td.textContent = t; tr.append(td);
    }
    tb.append(tr);
  }
}

function fmt(v) { return v === null || v === undefined ? "—" : String(v); }

function setBoundary(which, frame) {
  const c = S.view.clip;
  let start = c.start_frame, end = c.end_frame;
  if (which === "start") start = frame; else end = frame + 1;
  S.selected = which;
  if (start >= end) { showError(`start ${start} must come before the end ${end}; not saved`); return null; }
  renderSelected();
  return saveEdit({ start, end }, which === "start" ? `start at frame ${start}` : `end after frame ${end - 1}`);
}

function nudge(d) {
  if (!S.view) return;
  const c = S.view.clip;
  const n = S.nudge || { start: c.start_frame, end: c.end_frame, timer: null };
  if (S.selected === "start") n.start += d; else n.end += d;
  if (n.start < 0 || n.start >= n.end) { showError("a clip needs start < end and start ≥ 0"); return; }
  S.nudge = n;
  const f = S.selected === "start" ? n.start : n.end - 1;
  $("t-selected").textContent = `${S.selected} (${S.selected === "start" ? "first" : "last"} frame ${f}) …`;
  drawTimelines();
  if (S.preview) jumpTo(f);
  clearTimeout(n.timer);
  n.timer = setTimeout(flushNudge, NUDGE_SAVE_MS);
}

function flushNudge() {
  const n = S.nudge;
  if (!n) return;
  clearTimeout(n.timer);
  S.nudge = null;
  const c = S.view.clip;
  if (n.start !== c.start_frame || n.end !== c.end_frame) saveEdit({ start: n.start, end: n.end }, `nudge ${S.selected}`);
}

async function saveCommand() {
  const text = $("command").value;
  const override = $("action-override").value;
  const fields = {};
  if (text.trim() !== S.view.clip.command) fields.command = text;
  if (override) fields.action = override;
  if (!Object.keys(fields).length) { setSave("nothing to save"); return; }
  await saveEdit(fields, fields.command !== undefined ? "command edited" : "action override");
}

function review(status) {
  if (!S.view || S.view.gap) return null;
  const comment = $("comment").value;
  return enqueueWrite(S.view.clip.clip_id, (r) => `${status} → version ${r.version}`,
                      { path: "review", body: () => ({ status, comment }) });
}

function saveComment() {
  if (!S.view || S.view.gap) return null;  // a gap has no clip to comment on
  const comment = $("comment").value;
  return enqueueWrite(S.view.clip.clip_id, (r) => `comment saved → version ${r.version}`,
                      { path: "comment", body: () => ({ comment }) });
}

function undoLast() {
  if (!S.view || S.view.gap) return null;
  if ($("btn-undo").disabled) { setSave(`not undone: ${$("btn-undo").title}`); return null; }
  const reason = reasonFor("undo");
  return enqueueWrite(S.view.clip.clip_id, (r) => `undid batch ${r.undone} → version ${r.version}`,
                      { path: "undo", body: () => ({ reason }) });
}

// The implied-action line says which text its answer is for (data-command). While the field
// holds other text it shows "…", never the answer for the text before; an empty field needs
// no server ("empty command" at once).
function commandKey(text) { return text.trim().split(/\s+/).filter(Boolean).join(" ").toLowerCase(); }

function impliedPending(text) {
  const el = $("implied"), key = commandKey(text);
  if (!key) {
    el.textContent = "—"; el.dataset.action = ""; el.dataset.command = "";
    $("implied-note").textContent = "empty command";
    return true;
  }
  if (el.dataset.command !== key || el.textContent === "…") {
    el.textContent = "…"; el.dataset.action = ""; delete el.dataset.command;
    $("implied-note").textContent = "";
  }
  return false;
}

let impliedTimer = null;
function impliedLater(delay = 120) {
  clearTimeout(impliedTimer);
  if (impliedPending($("command").value)) return;
  impliedTimer = setTimeout(async () => {
    const text = $("command").value;
    try {
      const r = await api("POST", "/api/implied-action", { command: text });
      if ($("command").value !== text) return;
      $("implied").dataset.command = commandKey(text);
      $("implied").textContent = r.action ?? "—";
      $("implied").dataset.action = r.action ?? "";
      const notes = [];
      if (r.error) notes.push(r.error);
      if (r.flags.length) notes.push(`uncertain: ${r.flags.join(", ")}`);
      const c = S.view && S.view.clip;
      if (c && text.trim() === c.command && c.action && r.action && c.action !== r.action) {
        notes.push(`the clip's action ${c.action} overrides it`);
      }
      $("implied-note").textContent = notes.join(" · ");
    } catch (e) { $("implied-note").textContent = e.message; }
  }, delay);
}

// ---------------------------------------------------------------- history
async function loadHistory() {
  if (!S.view || S.view.gap) { if (S.view) $("history").replaceChildren(); return; }
  const id = S.view.clip.clip_id;
  const h = await api("GET", `/api/clip/${encodeURIComponent(id)}/history`);
  if (!S.view || S.view.clip.clip_id !== id) return;
  const ol = $("history");
  ol.replaceChildren();
  // One entry per batch (one user action, one undo unit), newest first.
  const batches = [];
  for (const e of h.events) {
    const last = batches.at(-1);
    if (last && last.id === e.batch_id) last.events.push(e);
    else batches.push({ id: e.batch_id, events: [e] });
  }
  for (const b of batches.reverse()) {
    const e0 = b.events[0];
    const li = document.createElement("li");
    li.dataset.batch = b.id;
    if (b.id === h.last_batch) li.className = "batch-last";
    const head = document.createElement("div");
    const who = document.createElement("span"); who.className = "who"; who.textContent = e0.actor;
    const when = document.createElement("span"); when.textContent = `v${e0.version} ${(e0.time || "").slice(11, 19)} `;
    when.title = e0.time || "";
    head.append(when, who, document.createTextNode(` ${e0.command || e0.operation}`));
    li.append(head);
    const derived = [];
    for (const e of b.events) {
      if (DERIVED.has(e.field)) { derived.push(e.field); continue; }
      const val = document.createElement("div"); val.className = "val";
      val.textContent = e.field ? `${e.field}: ${fmt(e.old)} → ${fmt(e.new)}` : `${e.operation}`;
      li.append(val);
    }
    if (derived.length) {
      const d = document.createElement("div"); d.className = "muted small";
      d.textContent = `also: ${derived.join(", ")}`;
      d.title = "fields that follow from the change (re-tagging, stale clip file, reviewer)";
      li.append(d);
    }
    if (e0.reason) { const why = document.createElement("div"); why.className = "muted"; why.textContent = e0.reason; li.append(why); }
    ol.append(li);
  }
  const u = $("btn-undo");
  // the team server lets people undo only their own batches (admins: anyone's): say so here
  const lastBy = [...new Set(h.events.filter((e) => e.batch_id === h.last_batch).map((e) => e.actor))].sort();
  const theirs = Boolean(h.last_batch && S.session.team && !can("undo_any")
                         && !(lastBy.length === 1 && lastBy[0] === S.session.user));
  u.disabled = !h.last_batch || theirs;
  u.title = theirs ? `the last change of this clip was made by ${lastBy.join(", ")}; you can undo only your own changes`
    : h.last_batch ? `undo batch ${h.last_batch} (${h.undo.command}) of this clip` : (h.undo ? h.undo.why : "nothing to undo");
  document.body.dataset.undoBy = lastBy.join(",");
  S.undo = h.undo;
}

// ---------------------------------------------------------------- timelines
function lanes(clips) {
  const ends = [], out = new Map();
  for (const c of clips.slice().sort((a, b) => a.start_frame - b.start_frame)) {
    let l = ends.findIndex((e) => e <= c.start_frame);
    if (l < 0) { l = ends.length; ends.push(0); }
    ends[l] = c.end_frame; out.set(c.clip_id, l);
  }
  return [out, Math.max(1, ends.length)];
}

const TL = { video: null, detail: null, drag: null };

function drawTimeline(canvas, from, to) {
  const dpr = window.devicePixelRatio || 1;
  const w = canvas.clientWidth, h = canvas.clientHeight;
  if (canvas.width !== Math.round(w * dpr)) { canvas.width = Math.round(w * dpr); canvas.height = Math.round(h * dpr); }
  const g = canvas.getContext("2d");
  g.setTransform(dpr, 0, 0, dpr, 0, 0);
  g.clearRect(0, 0, w, h);
  const X = (f) => ((f - from) / Math.max(1, to - from)) * w;
  const cur = S.view.clip;
  const clips = S.view.neighbours.map((c) => (c.clip_id === cur.clip_id ? pending(c) : c));
  const [laneOf, nl] = lanes(clips);
  const top = 14, lh = (h - top - 4) / nl;
  // gaps: frames no clip covers; overlaps: frames two clips cover
  const cover = coverage(clips, from, to);
  for (const [a, b, n] of cover) {
    if (n === 0) { g.fillStyle = "rgba(255,107,107,.35)"; g.fillRect(X(a), top, Math.max(1, X(b) - X(a)), h - top); }
    if (n > 1) { g.fillStyle = "rgba(255,180,84,.45)"; g.fillRect(X(a), top, Math.max(1, X(b) - X(a)), h - top); }
  }
  for (const c of clips) {
    const y = top + laneOf.get(c.clip_id) * lh;
    const isCur = c.clip_id === cur.clip_id;
    g.fillStyle = isCur ? "#5fb3ff" : statusColour(c.status);
    g.fillRect(X(c.start_frame) + 1, y + 2, Math.max(1, X(c.end_frame) - X(c.start_frame) - 2), lh - 4);
    if (isCur) {
      g.fillStyle = "#ffffff";
      for (const [which, f] of [["start", c.start_frame], ["end", c.end_frame]]) {
        g.fillRect(X(f) - (S.selected === which ? 2 : 1), top, S.selected === which ? 4 : 2, h - top);
      }
    }
  }
  if (S.preview && canvas.id === "tl-video") {
    g.strokeStyle = "rgba(255,255,255,.5)";
    g.strokeRect(X(S.preview.frames[0]), 1, X(S.preview.frames.at(-1) + 1) - X(S.preview.frames[0]), h - 2);
  }
  drawMarks(g, X, top, h);
  if (S.shown !== null) {
    g.fillStyle = "#ffb454";
    g.fillRect(X(S.shown + 0.5) - 1, 0, 2, h);
  }
  g.fillStyle = "#9aa1b2"; g.font = "11px sans-serif";
  g.fillText(String(from), 2, 11);
  const end = String(to); g.fillText(end, w - g.measureText(end).width - 2, 11);
  return { from, to, X, w };
}

function pending(c) {
  if (!S.nudge) return c;
  return { ...c, start_frame: S.nudge.start, end_frame: S.nudge.end };
}

function coverage(clips, from, to) {
  const ev = new Map();
  const add = (f, d) => ev.set(f, (ev.get(f) || 0) + d);
  for (const c of clips) {
    if (c.end_frame <= from || c.start_frame >= to) continue;  // outside the window: covers none of it
    add(Math.max(from, c.start_frame), 1); add(Math.min(to, c.end_frame), -1);
  }
  add(from, 0); add(to, 0);
  const keys = [...ev.keys()].filter((k) => k >= from && k <= to).sort((a, b) => a - b);
  const out = [];
  let n = 0;
  for (let i = 0; i < keys.length - 1; i++) { n += ev.get(keys[i]); out.push([keys[i], keys[i + 1], n]); }
  return out;
}

function statusColour(st) {
  return { accepted: "#2f7d57", rejected: "#a34545", fixed: "#7b5ea8", proposed: "#b0478f" }[st] || "#4a5163";
}

function drawTimelines() {
  if (!S.view) return;
  TL.video = drawTimeline($("tl-video"), 0, Math.max(S.view.video.frames || 0, ...S.view.neighbours.map((c) => c.end_frame)));
  if (S.preview) TL.detail = drawTimeline($("tl-detail"), S.preview.frames[0], S.preview.frames.at(-1) + 1);
}

function attachDrag(canvas, key) {
  canvas.addEventListener("pointerdown", (ev) => {
    const t = TL[key];
    if (!t || !S.view || S.view.gap) return;  // on a gap a drag marks a new clip (attachGapDrag)
    const x = ev.offsetX, c = pending(S.view.clip);
    const near = (f) => Math.abs(t.X(f) - x) <= 6;
    const which = near(c.start_frame) ? "start" : near(c.end_frame) ? "end" : null;
    if (!which) {  // a click elsewhere jumps there (inside the preview) or opens the clip under it
      const f = Math.floor(t.from + (x / t.w) * (t.to - t.from));
      if (S.preview && f >= S.preview.frames[0] && f <= S.preview.frames.at(-1)) jumpTo(f);
      else { const hit = S.view.neighbours.find((n) => n.start_frame <= f && f < n.end_frame); if (hit) openClip(hit.clip_id); else openAt(S.view.clip.video_id, f); }
      return;
    }
    S.selected = which;
    canvas.setPointerCapture(ev.pointerId);
    TL.drag = { which, start: c.start_frame, end: c.end_frame, key };
  });
  canvas.addEventListener("pointermove", (ev) => {
    const d = TL.drag, t = TL[key];
    if (!d || d.key !== key) return;
    const f = Math.round(t.from + (ev.offsetX / t.w) * (t.to - t.from));
    if (d.which === "start") d.start = Math.max(0, Math.min(f, d.end - 1)); else d.end = Math.max(f, d.start + 1);
    S.nudge = { start: d.start, end: d.end, timer: null };
    drawTimelines();
  });
  canvas.addEventListener("pointerup", () => {
    const d = TL.drag;
    if (!d || d.key !== key) return;
    TL.drag = null;
    S.nudge = null;
    const c = S.view.clip;
    if (d.start !== c.start_frame || d.end !== c.end_frame) saveEdit({ start: d.start, end: d.end }, `drag ${d.which}`);
    else drawTimelines();
  });
}

// ---------------------------------------------------------------- navigation
function neighbour(d) {
  if (!S.view) return null;
  if (S.view.gap) {  // from a gap: the clip right after it (Tab) or right before it (Shift+Tab)
    const g = S.view.clip, nb = S.view.neighbours;
    const c = d > 0 ? nb.filter((x) => x.start_frame >= g.end_frame).sort((a, b) => a.start_frame - b.start_frame)[0]
      : nb.filter((x) => x.end_frame <= g.start_frame).sort((a, b) => b.end_frame - a.end_frame)[0];
    return c ? c.clip_id : null;
  }
  const list = S.view.neighbours.slice().sort((a, b) => a.start_frame - b.start_frame || (a.clip_id < b.clip_id ? -1 : 1));
  const i = list.findIndex((c) => c.clip_id === S.view.clip.clip_id);
  const n = list[i + d];
  return n ? n.clip_id : null;
}

function queueStep(d) {
  const q = S.queue;
  if (!q.ids.length) return;
  const off = !S.view || q.ids.indexOf(viewKey()) < 0;  // off-queue: pos is where the clip was
  const p = Math.max(0, Math.min(q.ids.length - 1, off ? (d > 0 ? q.pos : q.pos - 1) : q.pos + d));
  if (p === q.pos && S.view && q.ids[p] === viewKey()) { setSave(d > 0 ? "end of the queue" : "start of the queue"); return; }
  q.pos = p;
  openItem(q.ids[p]).catch((e) => showError(e.message));
}

// ---------------------------------------------------------------- keys
function onKey(e) {
  const t = e.target;
  const inField = t instanceof HTMLInputElement || t instanceof HTMLSelectElement || t instanceof HTMLTextAreaElement;
  if (!$("overlay").hidden) {
    if (e.key === "?" || e.key === "Escape") { $("overlay").hidden = true; e.preventDefault(); }
    return;
  }
  if (inField) {
    if (e.key === "Escape") { t.blur(); e.preventDefault(); }
    return;
  }
  if (e.ctrlKey || e.metaKey) return;
  const k = e.key;
  const done = () => e.preventDefault();
  if (refusedKey(k, e.altKey)) return done();
  if (e.altKey && (k === "ArrowLeft" || k === "ArrowRight")) { nudge(k === "ArrowLeft" ? -1 : 1); return done(); }
  switch (k) {
    case " ": togglePlay(); return done();
    case "ArrowLeft": step(e.shiftKey ? -10 : -1); return done();
    case "ArrowRight": step(e.shiftKey ? 10 : 1); return done();
    case "Home": jumpTo(S.view.clip.start_frame); return done();
    case "End": jumpTo(S.view.clip.end_frame - 1); return done();
    case "[": if (S.shown !== null) { if (S.view.gap) markAt("start"); else setBoundary("start", S.shown); } return done();
    case "]": if (S.shown !== null) { if (S.view.gap) markAt("end"); else setBoundary("end", S.shown); } return done();
    case "n": case "N": if (S.view.gap) startCreate(); return done();
    case "s": case "S": splitHere(); return done();
    case "m": case "M": mergeNext(); return done();
    case "Delete": deleteClip(); return done();
    case "g": case "G": nextGap(); return done();
    case "b": case "B": S.selected = S.selected === "start" ? "end" : "start"; renderSelected(); drawTimelines(); return done();
    case "l": case "L": toggleLoop(); return done();
    case "-": case "_": setSpeed(-1); return done();
    case "+": case "=": setSpeed(1); return done();
    case "Tab": { const n = neighbour(e.shiftKey ? -1 : 1); if (n) openClip(n); else setSave("no more clips in this video"); return done(); }
    case "j": case "J": queueStep(1); return done();
    case "k": case "K": queueStep(-1); return done();
    case "a": case "A": if (!S.view.gap) review("accepted"); return done();
    case "r": case "R": if (!S.view.gap) review("rejected"); return done();
    case "e": case "E": case "Enter": $("command").focus(); $("command").select(); return done();
    case "o": case "O": $("action-override").focus(); return done();
    case "w": case "W": $("why").focus(); return done();
    case "c": case "C": if (!S.view.gap) $("comment").focus(); return done();
    case "u": case "U": if (!S.view.gap) undoLast(); return done();
    case "f": case "F": $("queue-status").focus(); return done();
    case "?": $("overlay").hidden = false; return done();
    default: return undefined;
  }
}

function wireFields() {
  $("command").addEventListener("input", () => { impliedLater(); complete(); });
  // Enter in the command or the override saves (or, on a gap, creates) and leaves the field,
  // so the next G / J / K is a key again, not a letter typed into it.
  const saveOrCreate = (e) => {
    if (e.key !== "Enter") return;
    e.preventDefault();
    e.target.blur();
    if (S.view && S.view.gap) createClip(); else saveCommand();
  };
  $("command").addEventListener("keydown", saveOrCreate);
  $("action-override").addEventListener("keydown", saveOrCreate);
  $("comment").addEventListener("keydown", (e) => { if (e.key === "Enter") { e.preventDefault(); saveComment(); } });
  $("why").addEventListener("keydown", (e) => { if (e.key === "Enter") { e.preventDefault(); e.target.blur(); } });
  $("edit").addEventListener("submit", (e) => e.preventDefault());
  $("btn-accept").addEventListener("click", () => review("accepted"));
  $("btn-reject").addEventListener("click", () => review("rejected"));
  $("btn-undo").addEventListener("click", undoLast);
  $("help-btn").addEventListener("click", () => { $("overlay").hidden = false; });
  $("stale-reload").addEventListener("click", () => openClip(S.view.clip.clip_id, { keepFrame: true }));
  $("stale-dismiss").addEventListener("click", () => { $("stale").hidden = true; setTimeout(catchUpLive, 0); });
  for (const id of ["queue-status", ...FACETS.map((f) => `f-${f}`), "f-since"]) {
    $(id).addEventListener("change", async () => {
      const first = await loadQueue(buildSpec(), null);
      await openItem(first);
      $(id).blur();
    });
  }
  const keys = $("keys");
  for (const [k, what] of KEYS) {
    const tr = keys.insertRow(); tr.insertCell().textContent = k; tr.insertCell().textContent = what;
  }
  attachDrag($("tl-video"), "video");
  attachDrag($("tl-detail"), "detail");
  attachGapDrag($("tl-video"), "video");
  attachGapDrag($("tl-detail"), "detail");
  window.addEventListener("resize", drawTimelines);
}

// Live updates (team server): the server pushes every batch that touches the video on
// screen; a change by someone else reloads the clip view unless this page is mid-edit.
const LIVE = { source: null, video: null, own: new Set(), deferred: null, leaving: false };

function follow(videoId) {
  if (!S.session || !S.session.team || LIVE.video === videoId) return;
  if (LIVE.source) LIVE.source.close();
  LIVE.video = videoId;
  const es = new EventSource(`/api/events?video=${encodeURIComponent(videoId)}`);
  LIVE.source = es;
  es.addEventListener("change", (ev) => onLiveChange(JSON.parse(ev.data)));
  es.addEventListener("bye", () => { es.close(); toLogin(); });
}

function onLiveChange(m) {
  if (LIVE.own.has(m.batch_id) || (m.actor === S.session.user && pendingWrites > 0)) return;  // this page's own
  document.body.dataset.liveVersion = String(m.version);
  const what = m.clips.length === 1 ? m.clips[0] : `${m.clips.length} clips`;
  $("live").textContent = `${m.actor} changed ${what} (${m.fields.join(", ") || m.command})`;
  $("live").hidden = false;
  if (!S.view) return;
  const cur = S.view.clip.clip_id;
  const editing = [$("command"), $("comment"), $("why"), $("action-override")].includes(document.activeElement);
  if (S.view.gap) {  // a gap: look again at the frame on screen (a clip made there now covers it)
    if (editing || S.mark.start !== null || S.mark.end !== null) return;  // mid-creation: the create says if it is stale
    const at = S.shown != null ? S.shown : S.view.clip.start_frame;
    openAt(S.view.clip.video_id, at).then(refreshCounts).catch((e) => showError(e.message));
    return;
  }
  if (pendingWrites > 0 || editing || S.nudge) {
    if (m.clips.includes(cur)) { LIVE.deferred = cur; $("live").textContent += ": shown once you leave the field"; }
    return;
  }
  openClip(cur, { keepFrame: true }).then(refreshCounts).catch((e) => showError(e.message));
}

// A change that came in while this page was mid-edit is shown once the person leaves the
// field and this page's own writes are answered (a stale edit's panel waits for its reload).
function catchUpLive() {
  const cur = S.view && S.view.clip.clip_id;
  if (!LIVE.deferred || LIVE.deferred !== cur) { LIVE.deferred = null; return; }
  const editing = [$("command"), $("comment"), $("why")].includes(document.activeElement);
  if (pendingWrites > 0 || editing || S.nudge || !$("stale").hidden) return;
  LIVE.deferred = null;
  $("live").textContent = $("live").textContent.replace(": shown once you leave the field", "");
  openClip(cur, { keepFrame: true }).then(refreshCounts).catch((e) => showError(e.message));
}

// One way out to the login form (logout, the stream's bye, a 401): a second navigation
// would abort the first one.
function toLogin() {
  if (LIVE.leaving) return;
  LIVE.leaving = true;
  if (LIVE.source) LIVE.source.close();
  location.assign("/login");
}

// The team server (v2c-data serve) says who is logged in and what their role may do; the
// page hides the rest. The server checks every request itself: this is only the view.
function can(perm) { return !S.session.permissions || S.session.permissions.includes(perm); }

// On this clip: the server's clip view lists the actions refused here (role, and an
// annotator's assignment); on a gap, creating needs the role's permission.
function canHere(perm) {
  if (!can(perm)) return false;
  return !(S.view && S.view.refused && perm in S.view.refused);
}

function whyNot(perm) {
  return (S.view && S.view.refused && S.view.refused[perm]) || (S.session.refusals || {})[perm] || `not allowed: ${perm}`;
}

// Keys of actions the user may not take here say why instead of sending a write the server refuses.
const KEY_PERMS = { a: "review", r: "review", c: "comment", n: "create", s: "split", m: "merge", delete: "delete",
                    u: "undo" };
const KEY_ROW_PERMS = { "A / R": "review", "C": "comment", "[ / ] on a gap": "create", "N": "create", "S": "split",
                        "M": "merge", "Delete": "delete" };

function refusedKey(k, alt) {
  if (!S.session || !S.session.team || !S.view) return false;
  const boundary = k === "[" || k === "]" || (alt && (k === "ArrowLeft" || k === "ArrowRight"));
  const perm = boundary ? (S.view.gap ? (alt ? null : "create") : "edit") : KEY_PERMS[k.toLowerCase()];
  if (!perm || canHere(perm)) return false;
  setSave(`not done: ${whyNot(perm)}`);
  document.body.dataset.refusedKey = `${k}:${perm}`;
  return true;
}

// The clip's own refusals hide the controls marked data-perm (the role's are hidden for good).
function applyClipRole() {
  if (!S.session || !S.session.team) return;
  for (const el of document.querySelectorAll("[data-perm]")) el.hidden = !canHere(el.dataset.perm);
  document.body.dataset.refused = Object.keys((S.view && S.view.refused) || {}).sort().join(",");
}

function applyRole(sess) {
  $("actor").textContent = `${sess.user} (${sess.role})`;
  document.body.dataset.role = sess.role;
  for (const el of document.querySelectorAll("[data-perm]")) el.hidden = !can(el.dataset.perm);
  for (const tr of $("keys").rows) {
    const perm = KEY_ROW_PERMS[tr.cells[0].textContent];
    if (perm && !can(perm)) tr.hidden = true;
  }
  for (const id of ["command", "comment", "why"]) $(id).addEventListener("blur", () => setTimeout(catchUpLive, 0));
  if (can("assign")) {
    $("team-btn").hidden = false;
    $("team-btn").addEventListener("click", showTeam);
    $("team-close").addEventListener("click", () => { $("team-overlay").hidden = true; });
  }
  const out = $("logout");
  out.hidden = false;
  out.addEventListener("click", async () => {
    LIVE.leaving = true;  // the stream's bye and the answer's 401 are this logout's own
    if (LIVE.source) LIVE.source.close();
    try { await api("POST", "/logout", {}); } catch (_) { /* the session is gone either way */ }
    location.assign("/login");
  });
}

const TEAM_COLUMNS = ["role", "assigned", "annotated", "annotated_accepted", "annotated_rejected", "reviewed",
                      "accepted", "rejected", "median_seconds_per_clip"];

async function showTeam() {
  try {
    const p = await api("GET", "/api/team/progress");
    const tb = $("team-table").querySelector("tbody");
    tb.replaceChildren();
    for (const [name, row] of Object.entries(p)) {
      const tr = tb.insertRow();
      tr.insertCell().textContent = name;
      for (const k of TEAM_COLUMNS) tr.insertCell().textContent = row[k] ?? "–";
    }
    $("team-overlay").hidden = false;
  } catch (e) { showError(`team progress: ${e.message}`); }
}

// An address typed into the open page (#clip=ID, #video=V&frame=F, #q=SPEC) goes there; the
// page's own position updates use replaceState, which fires no hashchange.
async function goToHash() {
  const h = new URLSearchParams(location.hash.slice(1));
  let first = null;
  if (h.has("q") && h.get("q") !== S.queue.spec) first = await loadQueue(h.get("q"), h.get("clip"));
  if (h.has("video")) await openAt(h.get("video"), Number(h.get("frame") || 0));
  else if (h.has("clip") && (!S.view || S.view.clip.clip_id !== h.get("clip"))) await openClip(h.get("clip"));
  else if (first !== null) await openItem(first);
}

async function main() {
  wireFields();
  window.addEventListener("hashchange", () => { goToHash().catch((e) => showError(e.message)); });
  watchFrames();
  document.addEventListener("keydown", onKey);
  try {
    S.session = await api("GET", "/api/session");
    $("dataset").textContent = S.session.dataset;
    $("actor").textContent = `reviewing as ${S.session.actor}`;
    if (S.session.team) applyRole(S.session);
    const h = new URLSearchParams(location.hash.slice(1));
    const spec = h.has("q") ? h.get("q") : S.session.default_queue;
    const first = await loadQueue(spec, h.get("clip"));
    api("GET", "/api/vocabulary").then((v) => { S.vocab = v; }).catch(() => {});
    if (h.has("video")) await openAt(h.get("video"), Number(h.get("frame") || 0));
    else await openItem(first);
  } catch (e) {
    showError(e.message);
  }
  document.body.dataset.ready = "1";
}

// ---------------------------------------------------------------- new clips: gaps, create, split, merge, delete
// A gap (frames no clip covers, or a video without clips) is shown like a clip whose
// clip_id is null: the same player, stepping, speeds and loop; [ and ] mark a new clip.
async function openAt(videoId, frame) {
  const token = ++S.loadToken;
  flushNudge();
  const loc = await api("GET", `/api/video/${encodeURIComponent(videoId)}/locate?frame=${Math.max(0, frame | 0)}`);
  if (token !== S.loadToken) return;
  if (loc.clip_id) { await openClip(loc.clip_id); if (S.preview) seekIndex(nearestIndex(frame)); return; }
  const g = loc.gap;
  const p = await api("GET", `/api/video/${encodeURIComponent(videoId)}/gap-preview?start=${g.start}&end=${g.end}&frame=${frame}`);
  if (token !== S.loadToken) return;
  S.view = { gap: true, version: loc.version, preview: p, neighbours: loc.neighbours, flags: [], video: { frames: loc.frames },
             refused: loc.refused,  // the team server: creating here may be refused (an annotator's unassigned video)
             clip: { clip_id: null, video_id: videoId, start_frame: g.start, end_frame: g.end, command: "", action: null },
             review: { status: "gap", reviewer: null, comment: null } };
  S.mark = { start: null, end: null };
  $("stale").hidden = true; showError("");
  follow(videoId);  // live updates on a gap too: another person's clip made here replaces the gap
  renderClip();
  $("s-clip").textContent = `gap ${g.start}–${g.end - 1} (${g.frames} frames, no clip)`;
  loadHistory();
  renderQueuePos();
  await loadPreview(S.view, token, frame);
  rememberPosition();
}

// The unannotated queue holds gaps, not clips: its ids are "gap:VIDEO:START" and S.queue.gaps
// has their frames. The item on screen is named the same way, so J / K and the position count it.
function viewKey() {
  if (!S.view) return null;
  return S.view.gap ? `gap:${S.view.clip.video_id}:${S.view.clip.start_frame}` : S.view.clip.clip_id;
}

function openItem(id) {
  const g = id && S.queue.gaps ? S.queue.gaps[id] : null;
  return g ? openAt(g.video_id, g.start) : openClip(id);
}

function nextGap() {
  const v = S.view;
  if (!v) return;
  const spans = v.neighbours.map((c) => [c.start_frame, c.end_frame]).sort((a, b) => a[0] - b[0]);
  let cur = v.clip.end_frame;
  for (const [a, b] of spans) { if (a > cur) break; if (b > cur) cur = b; }  // past the clips that follow on
  if (cur >= (v.video.frames ?? 0)) { setSave("no gap after this one in the video"); return; }
  openAt(v.clip.video_id, cur);
}

function markAt(which) {
  const f = S.shown;
  if (which === "start") S.mark.start = f; else S.mark.end = f + 1;
  if (S.mark.start !== null && S.mark.end !== null && S.mark.end <= S.mark.start) S.mark[which === "start" ? "end" : "start"] = null;
  const m = S.mark;
  document.body.dataset.mark = `${m.start ?? ""}-${m.end ?? ""}`;
  setSave(`new clip: ${m.start ?? "?"}–${m.end === null ? "?" : m.end - 1}`);
  renderSelected();
  drawTimelines();
}

function drawMarks(g, X, top, h) {
  if (!S.view || !S.view.gap) return;
  const m = S.mark;
  g.fillStyle = "rgba(176,71,143,.45)";
  if (m.start !== null && m.end !== null) g.fillRect(X(m.start), top, Math.max(1, X(m.end) - X(m.start)), h - top);
  g.fillStyle = "#ff4fc8";
  for (const f of [m.start, m.end]) if (f !== null) g.fillRect(X(f) - 1, top, 2, h - top);
}

function startCreate(note = "") {
  const m = S.mark, g = S.view.clip;
  if (m.start === null && m.end === null) { setSave("mark the new clip first: [ at its first frame, ] at its last"); return; }
  if (m.start === null) m.start = g.start_frame;
  if (m.end === null) m.end = g.end_frame;
  document.body.dataset.mark = `${m.start}-${m.end}`;
  drawTimelines();
  $("command").value = "";
  $("command").focus();
  impliedLater(0);
  setSave(`new clip ${m.start}–${m.end - 1}${note}: type its command, Enter creates it`);
}

// On a gap, a drag across either timeline marks a new clip: the frame under the pointer going
// down and the one going up are its first and last ([ and ]), then N (the command field opens;
// Enter creates it through the same path as the keys). A drag reaching over a clip is clamped
// to the open gap, and says so; a drag that starts on a clip or another gap opens that instead.
function frameAtX(t, x) { return Math.max(0, Math.min(t.to - 1, Math.floor(t.from + (x / t.w) * (t.to - t.from)))); }

function gapDragRange(a, b) {
  const g = S.view.clip;
  let start = Math.min(a, b), end = Math.max(a, b) + 1, note = "";
  if (start < g.start_frame || end > g.end_frame) {
    const hit = S.view.neighbours.filter((n) => n.start_frame < end && start < n.end_frame).map((n) => n.clip_id);
    start = Math.max(start, g.start_frame); end = Math.min(end, g.end_frame);
    note = ` (clamped to the gap ${g.start_frame}–${g.end_frame - 1}: the drag reached over ${hit.join(", ") || "the gap's end"})`;
  }
  return { start, end, note };
}

function attachGapDrag(canvas, key) {
  canvas.addEventListener("pointerdown", (ev) => {
    const t = TL[key];
    if (!t || !S.view || !S.view.gap || ev.button !== 0) return;
    const f = frameAtX(t, ev.offsetX), g = S.view.clip;
    if (f < g.start_frame || f >= g.end_frame) {
      const hit = S.view.neighbours.find((n) => n.start_frame <= f && f < n.end_frame);
      if (hit) openClip(hit.clip_id); else openAt(g.video_id, f);
      return;
    }
    canvas.setPointerCapture(ev.pointerId);
    TL.make = { key, from: f, to: f };
  });
  canvas.addEventListener("pointermove", (ev) => {
    const d = TL.make, t = TL[key];
    if (!d || d.key !== key) return;
    d.to = frameAtX(t, ev.offsetX);
    const r = gapDragRange(d.from, d.to);
    S.mark = { start: r.start, end: r.end };
    renderSelected();
    drawTimelines();
  });
  canvas.addEventListener("pointerup", (ev) => {
    const d = TL.make, t = TL[key];
    if (!d || d.key !== key) return;
    TL.make = null;
    d.to = frameAtX(t, ev.offsetX);
    if (d.to === d.from) {  // a click: go to that frame
      if (S.preview && d.from >= S.preview.frames[0] && d.from <= S.preview.frames.at(-1)) jumpTo(d.from);
      return;
    }
    const r = gapDragRange(d.from, d.to);
    S.mark = { start: r.start, end: r.end };
    startCreate(r.note);
  });
}

// Structural writes are queued with the others (one at a time, each with the version read).
function structural(url, body, label, after) {
  return chainWrite(async () => {
    try {
      const r = await api("POST", url, body);
      if (r.batch_id) LIVE.own.add(r.batch_id);
      setSave(label(r));
      await after(r);
      refreshCounts();  // the queue (a gap filled, a clip gone) and the menu's counts
      return r;
    } catch (e) {
      writeFailed(e, body);
      return null;
    }
  });
}

function createClip() {
  const m = S.mark, v = S.view;
  if (!v || !v.gap || m.start === null || m.end === null) { setSave("mark the new clip first ([ and ], then N)"); return null; }
  const body = { start: m.start, end: m.end, command: $("command").value, base_version: v.version };
  const override = $("action-override").value;
  if (override) body.action = override;  // a verb that implies no class: the class chosen, as an edit takes it
  $("command").blur();
  return structural(`/api/video/${encodeURIComponent(v.clip.video_id)}/create`, body,
                    (r) => `created ${r.clip.clip_id} → version ${r.version}`,
                    async (r) => { S.mark = { start: null, end: null }; await openClip(r.clip.clip_id); });
}

function clipWrite(path, body, label) {
  if (!S.view || S.view.gap) return null;
  const id = S.view.clip.clip_id;
  return structural(`/api/clip/${encodeURIComponent(id)}/${path}`, { ...body, base_version: S.bases[id] }, label,
                    async (r) => {
                      if (r.deleted) { await openAt(r.video_id, r.start_frame); return; }
                      S.bases[id] = r.view.version; await openClip(id, { keepFrame: true });
                    });
}

function splitHere() {
  if (S.shown === null) return null;
  return clipWrite("split", { at: S.shown }, (r) => `split at frame ${S.shown} → version ${r.version}`);
}

function mergeNext() { return clipWrite("merge-next", {}, (r) => `merged with ${r.merged} → version ${r.version}`); }

function deleteClip() {
  if (!S.view || S.view.gap) return null;
  if (!window.confirm(`Delete clip ${S.view.clip.clip_id}? (U on the gap's neighbours cannot bring it back; revert can)`)) return null;
  return clipWrite("delete", {}, (r) => `deleted ${r.deleted} → version ${r.version}`);
}

// The command a trained run gave this clip (v2c-data propose compared it), beside the annotated one.
async function showModel(clipId, token) {
  const el = $("model-says");
  el.textContent = "";
  let r;
  try { r = await api("GET", `/api/clip/${encodeURIComponent(clipId)}/model`); } catch (_) { return; }
  if (token !== S.loadToken) return;
  el.textContent = r.opinions.map((o) => `run ${o.run} says: ${o.command} (${o.action ?? "no action"}` +
    `${o.command === o.annotated ? ", as annotated" : `, BLEU-4 ${o.bleu4.toFixed(2)}`})`).join(" · ");
}

// Completion: the next word from the dataset's own vocabulary (agents first, then verbs,
// then objects, most frequent first, with counts); a word the dataset never used is flagged.
function complete() {
  const v = S.vocab;
  if (!v) return;
  const text = $("command").value;
  const words = text.split(/\s+/).filter(Boolean);
  const typing = /\S$/.test(text) ? words.pop() : "";
  const order = words.length === 0 ? [v.agents, v.verbs, v.objects] : words.length === 1 && v.agents.some(([w]) => w === words[0])
    ? [v.verbs, v.objects] : [v.objects, v.verbs];
  const seen = new Set(), opts = [];
  for (const list of order) for (const [w, n] of list) {
    if (w.startsWith(typing) && !seen.has(w) && opts.length < 12) { seen.add(w); opts.push([[...words, w].join(" "), `${w} (${n})`]); }
  }
  const dl = $("vocab-list");
  dl.replaceChildren(...opts.map(([value, label]) => { const o = document.createElement("option"); o.value = value; o.label = label; o.textContent = label; return o; }));
  const known = new Set([...v.agents, ...v.verbs, ...v.objects].map(([w]) => w));
  const unseen = text.split(/\s+/).filter((w) => w && !known.has(w.toLowerCase()));
  $("vocab-warn").textContent = unseen.length ? `never seen in this dataset: ${unseen.join(", ")}` : "";
}

main();
