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
// Keys (and the help rows, and the controls marked data-route) name the route they call; its
// permission is the server's one permission table (/api/session's routes), never a copy here.
export const KEY_ROUTES = { a: "clip.review", r: "clip.review", c: "clip.comment", n: "video.create", s: "clip.split",
                            m: "clip.merge-next", delete: "clip.delete", u: "clip.undo", t: "video.tracks",
                            y: "video.submit" };
export const KEY_ROW_ROUTES = { "A / R": "clip.review", "C": "clip.comment", "[ / ] on a gap": "video.create",
                                "N": "video.create", "S": "clip.split", "M": "clip.merge-next", "Delete": "clip.delete",
                                "T": "video.tracks", "Y": "video.submit" };

export function permOf(route) {
  const r = S.session && S.session.routes && S.session.routes[route];
  return r ? r.permission : null;
}

export function refusedKey(k, alt) {
  if (!S.session || !S.session.team || !S.view) return false;
  const boundary = k === "[" || k === "]" || (alt && (k === "ArrowLeft" || k === "ArrowRight"));
  const route = boundary ? (S.view.gap ? (alt ? null : "video.create") : "clip.edit") : KEY_ROUTES[k.toLowerCase()];
  const perm = route ? permOf(route) : null;
  if (!perm || canHere(perm)) return false;
  setSave(`not done: ${whyNot(perm)}`);
  document.body.dataset.refusedKey = `${k}:${perm}`;
  return true;
}

// The clip's own refusals hide the controls marked data-route (the role's are hidden for good).
export function applyClipRole() {
  if (!S.session || !S.session.team) return;
  for (const el of document.querySelectorAll("[data-route]")) el.hidden = !canHere(permOf(el.dataset.route));
  document.body.dataset.refused = Object.keys((S.view && S.view.refused) || {}).sort().join(",");
}

export function applyRole(sess) {
  $("actor").textContent = `${sess.user} (${sess.role})`;
  document.body.dataset.role = sess.role;
  for (const el of document.querySelectorAll("[data-route]")) el.hidden = !can(permOf(el.dataset.route));
  for (const tr of $("keys").rows) {
    const route = KEY_ROW_ROUTES[tr.cells[0].textContent];
    if (route && !can(permOf(route))) tr.hidden = true;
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
                      "accepted", "rejected", "median_seconds_per_clip", "tracks", "f1@50_others", "f1@50_adjudicated"];

export async function showTeam() {
  try {
    const p = await api("GET", "/api/team/progress");
    const tb = $("team-table").querySelector("tbody");
    tb.replaceChildren();
    for (const [name, row] of Object.entries(p)) {
      const tr = tb.insertRow();
      tr.insertCell().textContent = name;
      for (const k of TEAM_COLUMNS) {
        const v = row[k];
        tr.insertCell().textContent = typeof v === "number" && k.startsWith("f1@") ? v.toFixed(1) : (v ?? "–");
      }
    }
    $("team-overlay").hidden = false;
  } catch (e) { showError(`team progress: ${e.message}`); }
}
