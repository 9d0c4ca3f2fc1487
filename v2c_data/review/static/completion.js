// Completion from the dataset's vocabulary, and the command a trained run gave.
import { api } from "./api.js";
import { $, S } from "./state.js";

// The command a trained run gave this clip (v2c-data propose compared it), beside the annotated one.
export async function showModel(clipId, token) {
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
export function complete() {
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
