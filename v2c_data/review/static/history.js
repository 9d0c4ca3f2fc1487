// The clip's audit history, one entry per batch; the Undo button's state.
import { api } from "./api.js";
import { fmt } from "./edits.js";
import { follow } from "./live.js";
import { DERIVED } from "./queue.js";
import { $, S } from "./state.js";
import { can } from "./team.js";

// ---------------------------------------------------------------- history
export async function loadHistory() {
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
