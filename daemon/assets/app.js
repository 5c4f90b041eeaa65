// beed dashboard: plain JS, no library. Every value from the API reaches the page through
// textContent or an attribute set from code (never an HTML string), so nothing the API returns is
// ever parsed as HTML. With a token configured, every call (the event stream and images
// included) sends it as a bearer header; images are shown from blob: URLs.
"use strict";

const TOKEN_KEY = "beed-token";
const state = { runs: new Map(), loaded: false, live: false, streamAbort: null };

// ---- API ---------------------------------------------------------------------------------

class ApiError extends Error {
  constructor(status, body) {
    super((body && body.error) || `HTTP ${status}`);
    this.status = status;
    this.field = body && body.field;
  }
}

function authHeaders(extra) {
  const h = Object.assign({}, extra || {});
  const t = sessionStorage.getItem(TOKEN_KEY);
  if (t) h["Authorization"] = "Bearer " + t;
  return h;
}

async function call(method, path, body, headers) {
  const opts = { method, headers: authHeaders(headers) };
  if (body !== undefined) {
    if (body instanceof FormData) {
      opts.body = body;
    } else {
      opts.body = JSON.stringify(body);
      opts.headers["Content-Type"] = "application/json";
    }
  }
  const r = await fetch(path, opts);
  if (r.status === 401) {
    askToken(sessionStorage.getItem(TOKEN_KEY) ? "The token is wrong: the daemon refused it." : "");
    throw new ApiError(401, await r.json().catch(() => null));
  }
  if (!r.ok) throw new ApiError(r.status, await r.json().catch(() => null));
  if (r.status === 204) return null;
  const ct = r.headers.get("Content-Type") || "";
  return ct.includes("json") ? r.json() : r.text();
}

const api = {
  get: (p) => call("GET", p),
  post: (p, b) => call("POST", p, b),
  del: (p) => call("DELETE", p),
};

// Images need the token too: fetch them and show a blob: URL.
async function blobImage(img, path) {
  try {
    const r = await fetch(path, { headers: authHeaders(), cache: "no-store" });
    if (!r.ok) throw new ApiError(r.status, await r.json().catch(() => null));
    const url = URL.createObjectURL(await r.blob());
    if (img.dataset.blob) URL.revokeObjectURL(img.dataset.blob);
    img.dataset.blob = url;
    img.src = url;
    img.hidden = false;
  } catch (e) {
    img.hidden = true;
    const note = img.nextElementSibling;
    if (note && note.classList.contains("img-note")) note.textContent = e.message;
  }
}

// ---- Small DOM helpers ---------------------------------------------------------------------

function el(tag, attrs, ...kids) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v === undefined || v === null || v === false) continue;
    if (k === "class") e.className = v;
    else if (k === "text") e.textContent = v;
    else if (k.startsWith("on")) e.addEventListener(k.slice(2), v);
    else e.setAttribute(k, v === true ? "" : String(v));
  }
  for (const k of kids.flat()) {
    if (k === null || k === undefined) continue;
    e.append(k instanceof Node ? k : document.createTextNode(String(k)));
  }
  return e;
}

function show(...nodes) {
  const m = document.getElementById("main");
  m.replaceChildren(...nodes);
}

function banner(msg, ok) {
  const b = document.getElementById("banner");
  b.textContent = msg || "";
  b.hidden = !msg;
  b.classList.toggle("ok", !!ok);
}

const fmt = {
  num: (v, d = 2) => (v === null || v === undefined || !isFinite(v) ? "–" : Number(v).toFixed(d)),
  loss: (v) => (v === null || v === undefined ? "–" : Math.abs(v) >= 100 ? v.toFixed(0) : v.toPrecision(3)),
  dur: (s) => {
    if (s === null || s === undefined || !isFinite(s)) return "–";
    s = Math.round(s);
    const h = Math.floor(s / 3600), m = Math.floor((s % 3600) / 60);
    return h ? `${h} h ${m} min` : m ? `${m} min ${s % 60} s` : `${s} s`;
  },
  bytes: (n) => (n >= 1 << 30 ? (n / (1 << 30)).toFixed(2) + " GiB" : n >= 1 << 20 ? (n / (1 << 20)).toFixed(1) + " MiB" : (n / 1024).toFixed(1) + " KiB"),
  time: (ms) => new Date(ms).toLocaleString(),
};

function statusCell(run) {
  return el("span", { class: `status status-${run.status}`, text: run.status + (run.stop_requested ? ` (stopping: ${run.stop_requested})` : "") });
}

// What to do about a run's error, next to it.
function hint(run) {
  switch (run.status) {
    case "failed": return "Fix the cause it names, then resume the run.";
    case "interrupted": return "The daemon stopped while it ran: resume it.";
    case "paused": return "The robot needs a person: fix what it names, then resume.";
    case "stopped": return "Stopped on request: resume it to collect the rest.";
    default: return "";
  }
}

// ---- Token -----------------------------------------------------------------------------------

function askToken(msg) {
  const f = document.getElementById("token-form");
  f.hidden = false;
  document.getElementById("token-error").textContent = msg || "";
  document.getElementById("token").focus();
}

document.getElementById("token-form").addEventListener("submit", (ev) => {
  ev.preventDefault();
  sessionStorage.setItem(TOKEN_KEY, document.getElementById("token").value.trim());
  document.getElementById("token-form").hidden = true;
  startStream();
  route();
});

// ---- Live updates: one stream for every run ------------------------------------------------

function setLive(on) {
  state.live = on;
  const l = document.getElementById("live");
  l.textContent = on ? "live" : "offline";
  l.classList.toggle("on", on);
}

// EventSource cannot send headers, so the stream is a fetch with a streamed body.
async function startStream() {
  if (state.streamAbort) state.streamAbort.abort();
  const ctl = new AbortController();
  state.streamAbort = ctl;
  try {
    const r = await fetch("/v1/events", { headers: authHeaders(), signal: ctl.signal });
    if (r.status === 401) { askToken(sessionStorage.getItem(TOKEN_KEY) ? "The token is wrong: the daemon refused it." : ""); return; }
    if (!r.ok) throw new Error(`HTTP ${r.status}`);
    setLive(true);
    const reader = r.body.getReader();
    const dec = new TextDecoder();
    let buf = "";
    for (;;) {
      const { value, done } = await reader.read();
      if (done) break;
      buf += dec.decode(value, { stream: true });
      let i;
      while ((i = buf.indexOf("\n\n")) >= 0) {
        const block = buf.slice(0, i);
        buf = buf.slice(i + 2);
        let name = "message", data = "";
        for (const line of block.split("\n")) {
          if (line.startsWith("event:")) name = line.slice(6).trim();
          else if (line.startsWith("data:")) data += line.slice(5).trimStart();
        }
        if (data) onEvent(name, data);
      }
    }
  } catch (e) {
    if (ctl.signal.aborted) return;
  }
  setLive(false);
  if (state.streamAbort === ctl) setTimeout(startStream, 2000);
}

let refreshTimer = null;
function onEvent(name, data) {
  let v;
  try { v = JSON.parse(data); } catch { v = data; }
  if (name === "runs") {
    state.runs = new Map(v.runs.map((r) => [r.run_id, r]));
    state.loaded = true;
    rerender();
    return;
  }
  if (name === "lagged") { refreshRuns(); return; }
  const id = v.run_id;
  if (!id) return;
  if (name === "episode") {
    const r = state.runs.get(id);
    if (r) {
      r.episodes_done = v.episode + 1;
      r.interaction_rate_100 = v.interaction_rate_100;
      r.last_episode = v;
      r.episode_seconds = v.plan_s + v.step_s + v.train_s + v.commit_s + v.checkpoint_s;
    }
  }
  // The full view (status, error, stop requested) comes from the run itself, at most every
  // 300 ms whatever the event rate.
  clearTimeout(refreshTimer);
  refreshTimer = setTimeout(() => refreshRun(id), 300);
  rerender(id, name);
}

async function refreshRuns() {
  try {
    const v = await api.get("/v1/runs");
    state.runs = new Map(v.runs.map((r) => [r.run_id, r]));
    state.loaded = true;
    rerender();
  } catch (e) { /* shown by the next render */ }
}

async function refreshRun(id) {
  try {
    state.runs.set(id, await api.get(`/v1/runs/${encodeURIComponent(id)}`));
  } catch (e) {
    if (e.status === 404) state.runs.delete(id);
  }
  rerender(id);
}

// Re-renders what shows the runs, without rebuilding forms the user is typing in.
function rerender(id, eventName) {
  const view = currentView();
  if (view.name === "runs") renderRunsTable();
  if (view.name === "run" && (!id || id === view.arg)) renderRunLive(view.arg, eventName);
  if (view.name === "datasets" && (eventName === "version" || eventName === "end")) loadDatasets();
}

// ---- Views -----------------------------------------------------------------------------------

function currentView() {
  const h = decodeURIComponent(location.hash.replace(/^#\/?/, ""));
  const [name, ...rest] = h.split("/");
  const arg = rest.join("/");
  if (name === "run" && arg) return { name: "run", arg };
  if (name === "dataset" && arg) return { name: "dataset", arg };
  if (name === "datasets") return { name: "datasets" };
  if (name === "start") return { name: "start" };
  return { name: "runs" };
}

function route() {
  banner("");
  const v = currentView();
  if (v.name === "runs") viewRuns();
  else if (v.name === "run") viewRun(v.arg);
  else if (v.name === "datasets") viewDatasets();
  else if (v.name === "dataset") viewDataset(v.arg);
  else if (v.name === "start") viewStart();
}

window.addEventListener("hashchange", route);

// Runs list.
function viewRuns() {
  show(el("h1", { text: "Runs" }), el("div", { id: "runs-table" }));
  renderRunsTable();
}

function renderRunsTable() {
  const holder = document.getElementById("runs-table");
  if (!holder) return;
  const runs = [...state.runs.values()].sort((a, b) => b.updated_unix - a.updated_unix);
  if (!state.loaded) {
    holder.replaceChildren(el("p", { class: "muted", text: "Loading…" }));
    return;
  }
  if (!runs.length) {
    holder.replaceChildren(el("p", { class: "muted" }, "No runs yet. ", el("a", { href: "#/start", text: "Start one" }), "."));
    return;
  }
  const rows = runs.map((r) => {
    const le = r.last_episode || {};
    const eps = r.episode_seconds ? 1 / r.episode_seconds : null;
    const left = r.episodes_total - r.episodes_done;
    const eta = r.active && r.episode_seconds ? left * r.episode_seconds : null;
    return el("tr", { "data-run": r.run_id },
      el("td", {}, el("a", { href: `#/run/${encodeURIComponent(r.run_id)}`, text: r.run_id }),
        el("div", { class: "muted", text: `${r.method} · ${r.domain} · ${r.preset}` })),
      el("td", {}, statusCell(r)),
      el("td", { class: "num" }, el("progress", { max: r.episodes_total, value: r.episodes_done }),
        ` ${r.episodes_done}/${r.episodes_total}`),
      el("td", { class: "num", text: eps ? eps.toFixed(eps < 1 ? 3 : 2) : "–" }),
      el("td", { class: "num", text: eta !== null ? fmt.dur(eta) : "–" }),
      el("td", { class: "num", text: fmt.num(r.interaction_rate_100) }),
      el("td", { class: "num", text: `${fmt.loss(le.vae_loss)} / ${fmt.loss(le.dynamics_loss)} / ${fmt.loss(le.reward_loss)}` }),
      el("td", {}, r.error ? el("div", { class: "error", text: r.error }) : null,
        r.warning ? el("div", { class: "warning", text: r.warning }) : null,
        (r.error || ["interrupted", "stopped"].includes(r.status)) ? el("div", { class: "muted", text: hint(r) }) : null));
  });
  holder.replaceChildren(el("table", { id: "runs" },
    el("thead", {}, el("tr", {}, ...["run", "status", "progress", "episodes/s", "ETA", "interaction (last 100)", "losses VAE / dyn / reward", "error"].map((h) => el("th", { text: h })))),
    el("tbody", {}, rows)));
}

// One run.
function viewRun(id) {
  const q = encodeURIComponent(id);
  const img = (path, alt) => [el("img", { alt, "data-src": path, hidden: true }), el("div", { class: "img-note muted" })];
  show(
    el("p", {}, el("a", { href: "#/", text: "← runs" })),
    el("h1", { text: `Run ${id}` }),
    el("div", { class: "card", id: "run-summary" }),
    el("div", { class: "card actions" },
      el("button", { id: "stop-finish", onclick: () => act(id, "stop?mode=finish", "Stop after the episode in flight") }, "Stop (finish episode)"),
      el("button", { id: "stop-abandon", onclick: () => act(id, "stop?mode=abandon", "Stop now, dropping the episode in flight") }, "Stop (abandon episode)"),
      el("button", { id: "resume", onclick: () => act(id, "resume") }, "Resume"),
      el("button", { id: "delete-run", class: "danger", onclick: () => deleteRun(id) }, "Delete run")),
    el("div", { class: "charts" },
      el("div", { class: "card" }, el("h2", { text: "Interaction rate" }), ...img(`/v1/runs/${q}/charts/interaction.svg`, "interaction rate chart")),
      el("div", { class: "card" }, el("h2", { text: "Losses" }), ...img(`/v1/runs/${q}/charts/losses.svg`, "loss chart")),
      el("div", { class: "card" }, el("h2", { text: "Encoder and reward health" }), ...img(`/v1/runs/${q}/charts/health.svg`, "encoder and reward health chart"))),
    el("div", { class: "card frames" }, el("h2", { text: "Last episode" }), ...img(`/v1/runs/${q}/last-episode.png`, "frames of the last episode")),
    el("div", { class: "card examples" }, el("h2", { text: "Example images" }), ...img(`/v1/runs/${q}/examples.png`, "example images")),
    el("div", { class: "card" }, el("h2", { text: "Resolved config" }), el("pre", { class: "config", id: "run-config" })));
  api.get(`/v1/runs/${q}/config`).then((t) => { document.getElementById("run-config").textContent = t; }).catch((e) => {
    document.getElementById("run-config").textContent = e.message;
  });
  for (const i of document.querySelectorAll("main img[data-src]")) blobImage(i, i.dataset.src);
  if (!state.runs.has(id)) refreshRun(id); else renderRunLive(id);
}

const pct = (f) => (f === null || f === undefined ? "–" : `${fmt.num(100 * f, 0)} %`);
const snap = (s) => (s ? `#${s.seq} (${s.sha256.slice(0, 12)})` : "none yet");

// A learner's figures (state.json `learner`): is it what the collectors wait for?
function learnerLine(l) {
  return el("p", { class: "num", id: "run-learner" },
    `learner · newest snapshot ${snap(l.latest_snapshot)} · busy ${pct(l.busy_fraction)} (last 20 episodes ${pct(l.recent_busy_fraction)}) · ${l.backlog} committed episode(s) not trained on yet · ${l.pruned} snapshot(s) pruned`,
    l.bottleneck ? el("span", { class: "warning", text: " · the bottleneck: collectors wait for it (a faster device or a larger max_policy_lag helps)" }) : "");
}

// A collector of a learner (state.json `acting`).
function actingLine(a) {
  return el("p", { class: "num", id: "run-acting" }, "acts with learner ",
    el("a", { href: `#/run/${encodeURIComponent(a.learner)}`, text: a.learner }),
    `'s snapshot ${snap(a.snapshot)} · lag ${a.lag ?? "–"} episode(s) · waited ${fmt.dur(a.waited_s)} for snapshots (${pct(a.wait_fraction)} of its time)`);
}

// A learner's snapshots and which one each collector acts with, under the summary (the
// newest line per run is kept, so a re-render shows it at once).
const snapLines = new Map();
async function refreshSnapshots(id) {
  try {
    const v = await api.get(`/v1/runs/${encodeURIComponent(id)}/snapshots`);
    const box = document.getElementById("run-summary");
    if (!box) return;
    const old = document.getElementById("run-snapshots");
    const seqs = v.snapshots.map((s) => s.seq);
    const line = el("p", { class: "num", id: "run-snapshots" },
      `snapshots kept: ${seqs.length}${seqs.length ? ` (#${seqs[0]} … #${seqs[seqs.length - 1]})` : ""} · pruned: ${v.pruned.length}` +
      (v.acting.length ? ` · collectors acting: ${v.acting.map((a) => `${a.collector} on #${a.id.seq}`).join(", ")}` : ""));
    snapLines.set(id, line);
    if (old) old.replaceWith(line); else box.append(line);
  } catch (e) { /* the next event retries */ }
}

let lastImages = 0;
function renderRunLive(id, eventName) {
  const box = document.getElementById("run-summary");
  if (!box) return;
  const r = state.runs.get(id);
  if (!r) { box.replaceChildren(el("p", { class: "error", text: `No run '${id}'.` })); return; }
  const le = r.last_episode || {};
  box.replaceChildren(...[
    el("p", {}, statusCell(r), ` · ${r.method} on ${r.domain} (${r.preset}) · dataset `,
      el("a", { href: `#/dataset/${encodeURIComponent(r.dataset)}`, text: r.dataset }),
      r.last_version ? ` · newest version ${r.last_version}` : ""),
    el("p", { class: "num" }, el("progress", { max: r.episodes_total, value: r.episodes_done }),
      ` ${r.episodes_done}/${r.episodes_total} episodes · interaction (last 100) ${fmt.num(r.interaction_rate_100)} · last episode ${fmt.num(r.episode_seconds, 1)} s · losses VAE ${fmt.loss(le.vae_loss)}, dynamics ${fmt.loss(le.dynamics_loss)}, reward ${fmt.loss(le.reward_loss)}`),
    r.error ? el("p", { class: "error", id: "run-error", text: r.error }) : null,
    r.error ? el("p", { class: "muted", text: hint(r) }) : null,
    r.warning ? el("p", { class: "warning", text: r.warning }) : null,
    r.learner ? learnerLine(r.learner) : null,
    r.acting ? actingLine(r.acting) : null,
  ].filter(Boolean));
  if (r.learner && snapLines.has(id)) box.append(snapLines.get(id));
  if (r.learner && (eventName === undefined || eventName === "episode" || eventName === "end")) refreshSnapshots(id);
  document.getElementById("stop-finish").disabled = !r.active;
  document.getElementById("stop-abandon").disabled = !r.active;
  document.getElementById("resume").disabled = r.active || r.status === "finished";
  document.getElementById("delete-run").disabled = r.active;
  // New episodes: redraw the images, at most every 2 s.
  if ((eventName === "episode" || eventName === "end") && Date.now() - lastImages > 2000) {
    lastImages = Date.now();
    for (const i of document.querySelectorAll("main img[data-src]")) blobImage(i, i.dataset.src);
  }
}

async function act(id, what, confirmText) {
  if (confirmText && !confirm(`${confirmText}?`)) return;
  try {
    state.runs.set(id, await api.post(`/v1/runs/${encodeURIComponent(id)}/${what}`));
    banner(what.startsWith("stop") ? "Stop requested: the run commits what is complete and cuts a version." : "Resumed.", true);
    renderRunLive(id);
  } catch (e) { banner(e.message); }
}

async function deleteRun(id) {
  if (!confirm(`Delete run ${id}? Its folder (config, checkpoint, metrics) goes; its dataset stays.`)) return;
  try {
    await api.del(`/v1/runs/${encodeURIComponent(id)}`);
    state.runs.delete(id);
    location.hash = "#/";
    banner(`Run ${id} deleted.`, true);
  } catch (e) { banner(e.message); }
}

// Start form. A choice list is an array, or a function of GET /v1/catalog (the registries of
// domains and methods), so a new domain or method needs no edit here.
const FIELDS = [
  ["run_id", "Run id", "text", "", "optional: derived from method, domain and time"],
  ["domain", "Domain", (c) => c.domains.map((d) => d.name)],
  ["target", "Target block", ["pink", "green", "blue"], "", "blocks only"],
  ["method", "Method", (c) => c.methods.map((m) => m.name)],
  ["preset", "Preset", ["paper", "tiny"]],
  ["episodes", "Episodes", "number", "400"],
  ["seed", "Seed", "number", "0"],
  ["dataset", "Dataset", "text", "", "optional: derived from domain and method"],
  ["examples", "Generated examples", "number", "30", "how many example images the sim generates"],
];

let catalog = null;

async function viewStart() {
  try {
    catalog = catalog || await api.get("/v1/catalog");
  } catch (e) { banner(e.message); return; }
  const form = el("form", { class: "grid", id: "start-form", novalidate: true });
  for (const [name, label, kind0, dflt, help] of FIELDS) {
    const id = `f-${name}`;
    const kind = typeof kind0 === "function" ? kind0(catalog) : kind0;
    const input = Array.isArray(kind)
      ? el("select", { id, name }, kind.map((o) => el("option", { value: o, text: o })))
      : el("input", { id, name, type: kind, value: dflt || "", placeholder: help || "" });
    form.append(el("label", { for: id, text: label }), input, el("div", { class: "field-error", id: `err-${name}` }));
  }
  form.append(el("label", { for: "f-files", text: "Or upload examples" }),
    el("input", { id: "f-files", name: "files", type: "file", accept: "image/png", multiple: true }),
    el("div", { class: "field-error", id: "err-file" }));
  form.append(el("span"), el("button", { type: "submit", class: "primary", id: "start" }, "Start run"),
    el("div", { class: "field-error", id: "err-form" }));
  form.addEventListener("submit", submitStart);
  show(el("h1", { text: "Start a run" }), el("div", { class: "card" }, form));
}

function fieldOf(apiField) {
  // `sim.blocks.targets[0]` → target; `bee.x` → the form as a whole.
  if (!apiField) return "form";
  if (apiField.startsWith("sim.blocks.targets")) return "target";
  const top = apiField.split(/[.[]/)[0];
  return FIELDS.some((f) => f[0] === top) ? top : top === "file" || top === "width" || top === "height" ? "file" : "form";
}

function showFieldError(field, msg) {
  const f = fieldOf(field);
  const box = document.getElementById(`err-${f}`) || document.getElementById("err-form");
  box.textContent = msg;
  const input = document.getElementById(f === "file" ? "f-files" : `f-${f}`);
  if (input) { input.setAttribute("aria-invalid", "true"); input.focus(); }
}

async function submitStart(ev) {
  ev.preventDefault();
  const form = ev.target;
  for (const e of form.querySelectorAll(".field-error")) e.textContent = "";
  for (const e of form.querySelectorAll("[aria-invalid]")) e.removeAttribute("aria-invalid");
  const val = (n) => form.elements[n].value.trim();
  const cfg = { domain: val("domain"), method: val("method"), preset: val("preset"), episodes: Number(val("episodes")), seed: Number(val("seed")) };
  for (const n of ["run_id", "dataset"]) if (val(n)) cfg[n] = val(n);
  if (cfg.domain === "blocks") cfg.sim = { blocks: { targets: [val("target")] } };
  const button = document.getElementById("start");
  button.disabled = true;
  try {
    const files = form.elements.files.files;
    if (files.length) {
      const fd = new FormData();
      for (const f of files) fd.append("file", f, f.name);
      const set = await api.post("/v1/example-sets", fd);
      cfg.example_set = set.id;
    } else {
      cfg.examples = Number(val("examples"));
    }
    const run = await api.post("/v1/runs", cfg);
    state.runs.set(run.run_id, run);
    location.hash = `#/run/${encodeURIComponent(run.run_id)}`;
    banner(`Run ${run.run_id} started.`, true);
  } catch (e) {
    showFieldError(e.field, e.message);
  } finally {
    button.disabled = false;
  }
}

// Datasets.
function viewDatasets() {
  show(el("h1", { text: "Datasets" }), el("div", { id: "datasets-table" }, el("p", { class: "muted", text: "Loading…" })));
  loadDatasets();
}

async function loadDatasets() {
  const holder = document.getElementById("datasets-table");
  if (!holder) return;
  try {
    const v = await api.get("/v1/datasets");
    if (!v.datasets.length) { holder.replaceChildren(el("p", { class: "muted", text: "No datasets yet." })); return; }
    holder.replaceChildren(el("table", { id: "datasets" },
      el("thead", {}, el("tr", {}, ...["dataset", "current", "versions", "episodes", "frames", "written by"].map((h) => el("th", { text: h })))),
      el("tbody", {}, v.datasets.map((d) => el("tr", { "data-dataset": d.name },
        el("td", {}, el("a", { href: `#/dataset/${encodeURIComponent(d.name)}`, text: d.name })),
        el("td", { text: d.current || "–" }),
        el("td", { class: "num", text: d.versions.length }),
        el("td", { class: "num", text: d.total_episodes }),
        el("td", { class: "num", text: d.total_frames }),
        el("td", { text: d.writing_run || "" }))))));
  } catch (e) { holder.replaceChildren(el("p", { class: "error", text: e.message })); }
}

async function viewDataset(name) {
  const q = encodeURIComponent(name);
  show(el("p", {}, el("a", { href: "#/datasets", text: "← datasets" })), el("h1", { text: `Dataset ${name}` }), el("div", { id: "dataset-body" }));
  const body = document.getElementById("dataset-body");
  let d;
  try { d = await api.get(`/v1/datasets/${q}`); } catch (e) { body.replaceChildren(el("p", { class: "error", text: e.message })); return; }
  const spec = d.spec || {};
  body.replaceChildren(
    el("div", { class: "card" },
      el("p", {}, `${d.total_episodes} episodes, ${d.total_frames} frames in ${d.current || "no version yet"} · ${spec.domain} · ${spec.image ? `${spec.image.width}×${spec.image.height}` : ""} images · ${spec.fps} fps`),
      d.writing_run ? el("p", { class: "warning", text: `Run ${d.writing_run} writes it now.` }) : null,
      el("button", { class: "danger", id: "delete-dataset", disabled: !!d.writing_run, onclick: () => deleteDataset(name) }, "Delete dataset")),
    el("table", { id: "versions" },
      el("thead", {}, el("tr", {}, ...["version", "created", "episodes", "frames", "size", "provenance", ""].map((h) => el("th", { text: h })))),
      el("tbody", {}, d.version_details.slice().reverse().map((v) => el("tr", { "data-version": v.version },
        el("td", { text: v.version + (v.version === d.current ? " (CURRENT)" : "") }),
        el("td", { text: fmt.time(v.created_unix_ms) }),
        el("td", { class: "num", text: v.total_episodes }),
        el("td", { class: "num", text: v.total_frames }),
        el("td", { class: "num", text: fmt.bytes(v.bytes) }),
        el("td", { text: `${v.reason}${v.run_id ? ` (run ${v.run_id})` : ""}${v.parent ? `, parent ${v.parent}` : ""}` }),
        el("td", { class: "actions" },
          el("button", { onclick: () => download(name, v.version) }, "Download .tar"),
          el("button", { onclick: () => openManifest(name, v.version) }, "Manifest"),
          el("button", { class: "danger", disabled: v.version === d.current, title: v.version === d.current ? "CURRENT cannot be deleted" : "", onclick: () => deleteVersion(name, v.version) }, "Delete")))))));
}

async function download(name, v) {
  try {
    const t = await api.post(`/v1/datasets/${encodeURIComponent(name)}/versions/${v}/download-ticket`);
    // The one place a secret-like value travels in a URL: single-use, 60 s.
    const a = el("a", { href: t.url, download: `${name}-${v}.tar` });
    document.body.append(a);
    a.click();
    a.remove();
  } catch (e) { banner(e.message); }
}

async function openManifest(name, v) {
  try {
    const m = await api.get(`/v1/datasets/${encodeURIComponent(name)}/versions/${v}`);
    const blob = new Blob([JSON.stringify(m, null, 2)], { type: "application/json" });
    window.open(URL.createObjectURL(blob), "_blank", "noopener");
  } catch (e) { banner(e.message); }
}

async function deleteVersion(name, v) {
  if (!confirm(`Delete version ${v} of ${name}? Readers pinned to it will no longer find it.`)) return;
  try { await api.del(`/v1/datasets/${encodeURIComponent(name)}/versions/${v}`); banner(`${v} deleted.`, true); viewDataset(name); } catch (e) { banner(e.message); }
}

async function deleteDataset(name) {
  if (!confirm(`Delete dataset ${name}, every version and raw episode? This cannot be undone.`)) return;
  try { await api.del(`/v1/datasets/${encodeURIComponent(name)}`); banner(`Dataset ${name} deleted.`, true); location.hash = "#/datasets"; } catch (e) { banner(e.message); }
}

// ---- Start -----------------------------------------------------------------------------------

startStream();
route();
