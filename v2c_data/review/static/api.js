// Server calls: JSON in and out, the session's CSRF token, errors shown.
import { toLogin } from "./live.js";
import { $, S } from "./state.js";

// ---------------------------------------------------------------- server calls
export async function api(method, path, body) {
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

export function showError(msg) {
  const el = $("error");
  el.textContent = msg;
  el.hidden = !msg;
}

export function setSave(text) { $("t-save").textContent = text; }
