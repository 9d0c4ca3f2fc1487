// The team server's roles on the page (the server checks every request; this is the view) and the team panel.
import { api, setSave, showError } from "./api.js";
import { review } from "./edits.js";
import { LIVE, catchUpLive } from "./live.js";
import { $, S } from "./state.js";

// The team server (v2c-data serve) says who is logged in and what their role may do; the
// page hides the rest. The server checks every request itself: this is only the view.
export function can(perm) { return !S.session.permissions || S.session.permissions.includes(perm); }

// On this clip: the server's clip view lists the actions refused here (role, and an
// annotator's assignment); on a gap, creating needs the role's permission.
export function canHere(perm) {
  if (!can(perm)) return false;
  return !(S.view && S.view.refused && perm in S.view.refused);
}

export function whyNot(perm) {
  return (S.view && S.view.refused && S.view.refused[perm]) || (S.session.refusals || {})[perm] || `not allowed: ${perm}`;
}

// Keys of actions the user may not take here say why instead of sending a write the server refuses.
export const KEY_PERMS = { a: "review", r: "review", c: "comment", n: "create", s: "split", m: "merge", delete: "delete",
                    u: "undo" };
export const KEY_ROW_PERMS = { "A / R": "review", "C": "comment", "[ / ] on a gap": "create", "N": "create", "S": "split",
                        "M": "merge", "Delete": "delete" };

export function refusedKey(k, alt) {
  if (!S.session || !S.session.team || !S.view) return false;
  const boundary = k === "[" || k === "]" || (alt && (k === "ArrowLeft" || k === "ArrowRight"));
  const perm = boundary ? (S.view.gap ? (alt ? null : "create") : "edit") : KEY_PERMS[k.toLowerCase()];
  if (!perm || canHere(perm)) return false;
  setSave(`not done: ${whyNot(perm)}`);
  document.body.dataset.refusedKey = `${k}:${perm}`;
  return true;
}

// The clip's own refusals hide the controls marked data-perm (the role's are hidden for good).
export function applyClipRole() {
  if (!S.session || !S.session.team) return;
  for (const el of document.querySelectorAll("[data-perm]")) el.hidden = !canHere(el.dataset.perm);
  document.body.dataset.refused = Object.keys((S.view && S.view.refused) || {}).sort().join(",");
}

export function applyRole(sess) {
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

export const TEAM_COLUMNS = ["role", "assigned", "annotated", "annotated_accepted", "annotated_rejected", "reviewed",
                      "accepted", "rejected", "median_seconds_per_clip"];

export async function showTeam() {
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
