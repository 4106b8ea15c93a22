// The web status page's script: reads the /api/ endpoints (README, "Watching a study") every two seconds and
// draws the current view without reloading: #study, #runs, #run=ID, #transition (with the sensitivity),
// #explore, #parallel and #overlay, each with its settings after "?" so that a view can be shared. Charts are
// Chart.js 3 (Debian's libjs-chart.js, served by shearstudy as /chart.js); tests read them back with
// Chart.getChart(). In a report written by `shearstudy report` the answers are inlined (SHEARSTUDY_REPORT).
"use strict";

const POLL_MS = 2000;
const REPORT = window.SHEARSTUDY_REPORT || null;
const VIEWS = ["study", "runs", "run", "transition", "explore", "parallel", "overlay"];
const state = { studies: [], study: null, runs: null, allRuns: null, sort: { key: "id", up: true }, runCharts: {},
                runId: null, run: null, transitionCharts: [], transitionKey: null, sensitivityCharts: [],
                quantities: null, missingRun: null, failuresSeen: null, charts: {}, seriesCache: {} };
// The exponents d ln y / d ln K* each family shows (with the quantity of the curves, when it is another).
const EXPONENT_QUANTITIES = ["sigma_xy", "sigma_yy", "P"];
const SERIES_COLORS = ["#1565c0", "#2e7d32", "#c62828", "#6a1b9a", "#ef6c00", "#00838f", "#5d4037", "#ad1457",
                       "#546e7a", "#9e9d24"];

// Four significant digits, as a user reads a table; "–" for a missing value (null: NaN in the database).
function num(x, digits = 4) {
  if (x === null || x === undefined || Number.isNaN(x)) return "–";
  if (typeof x !== "number") return String(x);
  if (Number.isInteger(x) && Math.abs(x) < 1e15) return String(x);
  return String(Number(x.toPrecision(digits)));
}
function pm(r) { return r && r.mean !== null ? `${num(r.mean)} ± ${num(r.err, 2)}` : "–"; }
function el(tag, attrs = {}, text = "") {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
  if (text !== "") e.textContent = text;
  return e;
}
function duration(s) {
  if (s === null || s === undefined || !Number.isFinite(s)) return "?";
  if (s < 90) return `${Math.round(s)} s`;
  if (s < 5400) return `${Math.round(s / 60)} min`;
  return `${(s / 3600).toFixed(1)} h`;
}
function finite(x) { return typeof x === "number" && Number.isFinite(x); }

// ------------------------------------------------------------------------------------------ quantities, units
// Every quantity's unit and definition come from /api/quantities (sim/quantities.h); the parameters' from the
// parameter table.
function quantityInfo(name) {
  const q = state.quantities && state.quantities.byName[name];
  return q || { name, unit: "1", description: name };
}
function axisLabel(name) {
  const q = quantityInfo(name);
  return q.unit && q.unit !== "1" ? `${name} [${q.unit}]` : name;
}
function shortDescription(name) {
  const d = quantityInfo(name).description;
  return d.split(" (")[0];
}
function parameterInfo(column) {
  const p = state.quantities && state.quantities.parameters.find(x => x.column === column);
  return p || { column, key: column, units: "", meaning: column };
}
function parameterLabel(column) {
  const p = parameterInfo(column);
  return p.units && p.units !== "1" ? `${p.key} [${p.units}]` : p.key;
}
function definitionList(dl, names, parameters = []) {
  dl.replaceChildren();
  for (const column of parameters) {
    const p = parameterInfo(column);
    dl.append(el("dt", {}, p.key), el("dd", {}, `${p.meaning}${p.units && p.units !== "1" ? ` (${p.units})` : ""}`));
  }
  for (const name of names) {
    const q = quantityInfo(name);
    dl.append(el("dt", {}, name), el("dd", {}, `${q.description}${q.unit !== "1" ? `; in ${q.unit}` : ""}`));
  }
}

// ---------------------------------------------------------------------------------------- chart plugins
// Error bars (a point's `err`, one standard error) as whiskers; shaded bands (`options.plugins.bands`); a white
// background so that a chart saved as PNG reads on any viewer.
const errorBarsPlugin = {
  id: "errorBars",
  afterDatasetsDraw(chart) {
    const ctx = chart.ctx;
    chart.data.datasets.forEach((ds, i) => {
      if (!ds.errorBars) return;
      const meta = chart.getDatasetMeta(i);
      if (meta.hidden) return;
      const y = chart.scales[meta.yAxisID];
      ctx.save();
      ctx.strokeStyle = ds.borderColor;
      ctx.lineWidth = 1;
      meta.data.forEach((point, k) => {
        const d = ds.data[k];
        if (!d || !finite(d.err) || !finite(d.y) || point.skip) return;
        let low = d.y - d.err;
        if (y.type === "logarithmic" && low <= 0) low = y.min;
        const top = Math.max(chart.chartArea.top, y.getPixelForValue(d.y + d.err));
        const bottom = Math.min(chart.chartArea.bottom, y.getPixelForValue(low));
        ctx.beginPath();
        ctx.moveTo(point.x, top); ctx.lineTo(point.x, bottom);
        ctx.moveTo(point.x - 3, top); ctx.lineTo(point.x + 3, top);
        ctx.moveTo(point.x - 3, bottom); ctx.lineTo(point.x + 3, bottom);
        ctx.stroke();
      });
      ctx.restore();
    });
  },
};
const bandsPlugin = {
  id: "bands",
  beforeDatasetsDraw(chart, args, options) {
    const bands = (options && options.list) || [];
    const area = chart.chartArea, ctx = chart.ctx;
    for (const b of bands) {
      const x0 = b.x0 === undefined ? area.left : Math.max(area.left, chart.scales.x.getPixelForValue(b.x0));
      const x1 = b.x1 === undefined ? area.right : Math.min(area.right, chart.scales.x.getPixelForValue(b.x1));
      let y0 = b.y0 === undefined ? area.bottom : chart.scales.y.getPixelForValue(b.y0);
      let y1 = b.y1 === undefined ? area.top : chart.scales.y.getPixelForValue(b.y1);
      if (Math.abs(y0 - y1) < 2) { const m = (y0 + y1) / 2; y0 = m + 1; y1 = m - 1; }  // at least visible
      ctx.save();
      ctx.fillStyle = b.color || "rgba(0,0,0,0.12)";
      ctx.fillRect(Math.min(x0, x1), Math.max(area.top, Math.min(y0, y1)), Math.abs(x1 - x0),
                   Math.min(area.bottom, Math.max(y0, y1)) - Math.max(area.top, Math.min(y0, y1)));
      ctx.restore();
    }
  },
};
const backgroundPlugin = {
  id: "whiteBackground",
  beforeDraw(chart) {
    const ctx = chart.ctx;
    ctx.save();
    ctx.globalCompositeOperation = "destination-over";
    ctx.fillStyle = "#fff";
    ctx.fillRect(0, 0, chart.width, chart.height);
    ctx.restore();
  },
};
if (window.Chart) Chart.register(errorBarsPlugin, bandsPlugin, backgroundPlugin);

// Decade ticks on a logarithmic axis: 1e-4 ... 1e2, nothing between.
function logAxis(title) {
  return { type: "logarithmic", title: { display: true, text: title },
           ticks: { autoSkip: false, callback: v => {
             const l = Math.log10(v);
             return Math.abs(l - Math.round(l)) < 1e-9 ? (Math.abs(l) < 3 ? String(Number(v)) : `1e${Math.round(l)}`) : "";
           } } };
}
function linearAxis(title) { return { type: "linear", title: { display: true, text: title } }; }
// A logarithmic axis where the values are positive and span a decade or more.
function spansDecades(values) {
  const v = values.filter(finite);
  return v.length > 1 && v.every(x => x > 0) && Math.max(...v) / Math.min(...v) >= 10;
}

// A chart in a box of its own, with a PNG button above it.
function chartBox(parent, id, tall = false) {
  const holder = el("div", { class: "chart-holder" });
  const button = el("button", { class: "png", "data-chart": id }, "PNG");
  const box = el("div", { class: `chart-box${tall ? " tall" : ""}` }), canvas = el("canvas", { id });
  box.append(canvas);
  holder.append(button, box);
  parent.append(holder);
  return canvas;
}
function savePng(id) {
  const chart = Chart.getChart(id);
  if (!chart) return;
  const a = el("a", { download: `${id}.png`, href: chart.toBase64Image("image/png", 1) });
  document.body.append(a);
  a.click();
  a.remove();
}
document.addEventListener("click", e => {
  const button = e.target.closest && e.target.closest("button.png");
  if (button) savePng(button.dataset.chart);
});

function download(name, type, text) {
  const a = el("a", { download: name, href: URL.createObjectURL(new Blob([text], { type })) });
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(a.href), 10000);
}
function csvCell(v) {
  if (v === null || v === undefined) return "";
  const s = typeof v === "number" ? String(v) : String(v);
  return /[",\n]/.test(s) ? `"${s.replace(/"/g, '""')}"` : s;
}
function csv(header, rows) { return [header, ...rows].map(r => r.map(csvCell).join(",")).join("\n") + "\n"; }

// ------------------------------------------------------------------------------------------ the URL's state
// "#VIEW?name=value&...": the view (run=ID for one run) and every setting of every view, so that a link shows
// what its sender saw. Settings missing from a new hash keep their values.
const params = new URLSearchParams();
// Takes the settings of a hash the user followed or typed.
function readHash() {
  const query = location.hash.replace(/^#/, "").split("?")[1] || "";
  for (const [k, v] of new URLSearchParams(query)) params.set(k, v);
}
function view() {
  const head = location.hash.replace(/^#/, "").split("?")[0];
  if (head.startsWith("run=")) return { name: "run", id: Number(head.slice(4)) };
  return { name: VIEWS.includes(head) && head !== "run" ? head : "study" };
}
function viewHead(v) { return v.name === "run" ? `run=${v.id}` : v.name; }
function writeUrl() {
  const v = view(), q = params.toString();
  const target = `#${viewHead(v)}${q ? `?${q}` : ""}`;
  if (location.hash !== target) history.replaceState(null, "", target);
}
function setParam(name, value) {
  if (value === null || value === undefined || value === "") params.delete(name);
  else params.set(name, String(value));
  writeUrl();
}
function selection() {
  return (params.get("sel") || "").split(",").filter(Boolean).map(Number).filter(n => n > 0);
}

function showMessage(text) {
  const m = document.getElementById("message");
  m.hidden = !text;
  m.textContent = text || "";
}

async function api(path) {
  if (REPORT) {
    if (!(path in REPORT.answers)) throw new Error(`${path} is not in this report`);
    const answer = REPORT.answers[path];
    if (answer.status !== 200) { const e = new Error(answer.body.error); e.status = answer.status; throw e; }
    return answer.body;
  }
  const response = await fetch(path, { cache: "no-store" });
  const body = await response.json();
  if (!response.ok) { const e = new Error(body.error || response.statusText); e.status = response.status; throw e; }
  return body;
}

// ------------------------------------------------------------------------------------------------ the study
function renderStudy(doc) {
  document.getElementById("database").textContent = doc.database;
  const select = document.getElementById("study-select");
  const ids = doc.studies.map(s => String(s.id));
  if ([...select.options].map(o => o.value).join() !== ids.join()) {
    select.replaceChildren(...doc.studies.map(s => el("option", { value: s.id }, s.name)));
    if (state.study === null || !ids.includes(String(state.study))) state.study = doc.studies.length ? doc.studies[0].id : null;
    select.value = state.study;
  }
  const study = doc.studies.find(s => s.id === state.study);
  watchFailures(study);
  const summary = document.getElementById("study-summary");
  if (!study) { summary.textContent = "The database holds no study."; return; }
  const cards = el("div", { class: "cards" });
  const counts = el("div", { class: "card", id: "card-runs" });
  counts.append(el("h3", {}, `${study.name}: ${study.runs} runs`));
  for (const [status, n] of Object.entries(study.by_status))
    counts.append(el("div", { class: n > 0 ? `status-${status}` : "zero", "data-status": status, "data-count": n },
                     `${status}: ${n}`));
  cards.append(counts);
  const work = el("div", { class: "card", id: "card-work" });
  const done = study.particle_steps.done, left = study.particle_steps.left;
  const share = done + left > 0 ? done / (done + left) : 1;
  const from = study.particle_steps.expected_from;
  work.append(el("h3", {}, "work (particle-steps)"), el("div", {}, `done ${num(done, 3)}`),
              el("div", {}, `left: about ${num(study.particle_steps.expected_left, 3)}, at most ${num(left, 3)}`));
  const bar = el("div", { class: "bar" }), fill = el("div");
  fill.style.width = `${(100 * share).toFixed(1)}%`;
  bar.append(fill);
  work.append(bar);
  cards.append(work);
  if (doc.live) {
    const live = el("div", { class: "card", id: "card-live" });
    live.append(el("h3", {}, "this session"),
                el("div", {}, `${doc.live.busy} of ${doc.live.threads} threads busy`),
                el("div", {}, `throughput ${num(doc.live.throughput, 3)} particle-steps/s`),
                el("div", { id: "eta-expected", "data-seconds": JSON.stringify(study.eta_expected_s) },
                   `expected to finish in ${duration(study.eta_expected_s)}`),
                el("div", { id: "eta-bound" }, `at most ${duration(doc.live.eta_s)}`),
                el("div", { class: "hint" },
                   `expected: the runs left taken to ${num(100 * from.strain_fraction, 2)}% of their max_strain, the mean ` +
                   `share the ${from.finished_runs} finished runs of this study needed (100% before any finished), ` +
                   `at the throughput so far; the bound takes every run to max_strain`),
                el("div", {}, `running for ${duration(doc.live.elapsed_s)}`));
    cards.append(live);
  }
  const description = el("p", { id: "study-description" }, study.description || "(the study file has no description)");
  const created = el("p", { class: "hint" }, `created ${study.created} by shearstudy ${study.code_version}`);
  summary.replaceChildren(description, cards, created);
  const rows = (id, list, cells) => {
    const body = document.querySelector(`#${id} tbody`);
    body.replaceChildren(...list.map(item => {
      const tr = el("tr");
      for (const [text, cls] of cells(item)) tr.append(el("td", cls ? { class: cls } : {}, text));
      return tr;
    }));
    if (!list.length) {
      const tr = el("tr");
      tr.append(el("td", { class: "text", colspan: 3 }, "none"));
      body.append(tr);
    }
  };
  rows("failures", study.failures, f => [[String(f.run_id)], [f.label, "text"], [f.reason, "text"]]);
  rows("not-converged", study.not_converged, r => [[String(r.run_id)], [r.label, "text"], [num(r.total_strain)]]);
}

// A visible alert when a run fails: the ones failed when the page opened, then each new one.
function watchFailures(study) {
  if (!study) return;
  const failed = study.failures.map(f => f.run_id);
  if (state.failuresSeen === null || state.failuresSeen.study !== study.id) {
    state.failuresSeen = { study: study.id, ids: new Set(failed) };
    if (failed.length) alertUser(`${failed.length} run${failed.length > 1 ? "s" : ""} of ${study.name} failed: ` +
                                 study.failures.map(f => `run ${f.run_id} (${f.reason})`).join("; "));
    return;
  }
  const fresh = study.failures.filter(f => !state.failuresSeen.ids.has(f.run_id));
  for (const f of fresh) state.failuresSeen.ids.add(f.run_id);
  if (fresh.length) alertUser(fresh.map(f => `run ${f.run_id} failed: ${f.reason}`).join("; "));
}
function alertUser(text) {
  document.getElementById("alert-text").textContent = text;
  document.getElementById("alert").hidden = false;
}

function renderProvenance(doc) {
  const box = document.getElementById("provenance");
  const builds = el("table", { id: "builds" });
  const head = el("tr");
  ["build", "version", "source", "compiler", "march", "type", "runs"].forEach(h => head.append(el("th", {}, h)));
  builds.append(head, ...doc.builds.map(b => {
    const tr = el("tr");
    [b.id, b.version, b.source, b.compiler, b.march, b.build_type, b.runs].forEach(v => tr.append(el("td", {}, String(v))));
    return tr;
  }));
  const hosts = {};
  for (const a of doc.attempts) {
    const h = hosts[a.host] || (hosts[a.host] = { attempts: 0, runs: new Set(), first: a.started, last: a.ended });
    h.attempts++;
    h.runs.add(a.run_id);
    if (a.ended && (!h.last || a.ended > h.last)) h.last = a.ended;
  }
  const hostTable = el("table", { id: "hosts" });
  const hh = el("tr");
  ["host", "attempts", "runs", "first start", "last end"].forEach(h => hh.append(el("th", {}, h)));
  hostTable.append(hh, ...Object.entries(hosts).map(([host, h]) => {
    const tr = el("tr");
    [host, h.attempts, h.runs.size, h.first, h.last || "–"].forEach(v => tr.append(el("td", {}, String(v))));
    return tr;
  }));
  const command = el("p", {}, "");
  command.append("made by ", el("code", {}, `shearstudy run ${doc.study}.json --db ${state.database || "DB"}`),
                 " (the study file below; a run resumed after a stop is a new attempt)");
  const spec = el("details", {});
  spec.append(el("summary", {}, "the study file as registered"), el("pre", {}, JSON.stringify(doc.spec, null, 2)));
  box.replaceChildren(command, el("h3", {}, "builds"), builds, el("h3", {}, "hosts"), hostTable, spec);
  renderTimeline(doc);
}

// Attempts on a time axis. The store records when and on which host each attempt ran, not on which thread:
// the lanes are the least that hold the attempts without overlap, one per thread (or rank) at work.
function renderTimeline(doc) {
  const attempts = doc.attempts.map(a => ({ ...a, t0: Date.parse(a.started), t1: a.ended ? Date.parse(a.ended) : null }))
    .filter(a => finite(a.t0)).sort((a, b) => a.t0 - b.t0);
  const note = document.getElementById("timeline-note");
  if (!attempts.length) { note.textContent = "No run has started yet."; return; }
  const now = REPORT ? Math.max(...attempts.map(a => a.t1 || a.t0)) : Date.now();
  const origin = attempts[0].t0;
  const lanes = {}, labels = [];
  const status = {};
  if (state.runs) for (const r of state.runs.runs) status[r.id] = r.live ? "running" : r.status;
  const data = attempts.map(a => {
    const end = a.t1 || now;
    const list = lanes[a.host] || (lanes[a.host] = []);
    let lane = list.findIndex(t => t <= a.t0);
    if (lane < 0) { lane = list.length; list.push(end); } else list[lane] = end;
    const label = `${a.host} #${lane + 1}`;
    if (!labels.includes(label)) labels.push(label);
    return { x: [(a.t0 - origin) / 1000, (end - origin) / 1000], y: label, run: a.run_id, attempt: a.attempt,
             open: !a.t1 };
  });
  const colors = { done: "#2e7d32", not_converged: "#ef6c00", failed: "#c62828", running: "#1565c0",
                   interrupted: "#9e9e9e", pending: "#bdbdbd" };
  const set = { label: "attempts", data, borderSkipped: false, barPercentage: 0.8,
                backgroundColor: data.map(d => colors[status[d.run]] || (d.open ? colors.running : "#78909c")) };
  note.textContent = `${attempts.length} attempts of ${new Set(attempts.map(a => a.run_id)).size} runs, in seconds ` +
    `from the first start; colour: the run's status (green done, orange not converged, red failed, blue running). ` +
    `Lanes: the fewest that hold the attempts without overlap, one per busy thread or rank (the store records hosts, not threads).`;
  const chart = state.charts.timeline;
  if (chart) {
    chart.data.labels = labels;
    chart.data.datasets = [set];
    chart.update("none");
    return;
  }
  state.charts.timeline = new Chart(document.getElementById("timeline"), {
    type: "bar", data: { labels, datasets: [set] },
    options: { animation: false, maintainAspectRatio: false, indexAxis: "y",
               plugins: { legend: { display: false },
                          tooltip: { callbacks: { label: c => `run ${c.raw.run} attempt ${c.raw.attempt}: ` +
                                                             `${num(c.raw.x[0], 3)}-${num(c.raw.x[1], 3)} s` } } },
               scales: { x: linearAxis("seconds since the first start"), y: { title: { display: true, text: "lane" } } } } });
}

// ------------------------------------------------------------------------------------------------- the runs
function runColumns(doc) {
  // The parameter columns whose values differ between the runs (all of them when there is one run), then the
  // outcome and the key results.
  const varying = doc.parameters.filter(p => p.role !== "bookkeeping" &&
    (doc.runs.length < 2 || new Set(doc.runs.map(r => r.parameters[p.column])).size > 1));
  const columns = [{ key: "select", title: "", value: r => selection().includes(r.id), sticky: true, select: true },
                   { key: "id", title: "run", value: r => r.id, sticky: true, names: ["run"] }];
  for (const p of varying)
    columns.push({ key: p.column, title: p.key === p.column ? p.key : p.column, value: r => r.parameters[p.column],
                   tip: `${p.meaning} (${p.units})`, sticky: true, parameter: true,
                   names: [p.key, p.column, ...(p.column === "kstar" ? ["K*"] : [])] });
  columns.push({ key: "status", title: "status", value: r => (r.live ? "running" : r.status), text: true },
               { key: "total_strain", title: "strain", value: r => (r.live ? r.live.strain : r.total_strain) },
               { key: "steady_state_start_strain", title: "steady from", value: r => r.steady_state_start_strain,
                 names: ["steady"] });
  for (const q of doc.quantities)
    columns.push({ key: q, title: q, value: r => r.results[q].mean, error: r => r.results[q].err, quantity: true,
                   tip: quantityInfo(q).description });
  return columns;
}

function numberOf(text) {
  const x = Number(text);
  return text.trim() !== "" && Number.isFinite(x) ? x : null;
}
// Equal as the table prints them (four significant digits), or exactly.
function sameNumber(x, y) {
  return typeof x === "number" && (x === y || Number(x.toPrecision(4)) === Number(y.toPrecision(4)));
}
function findColumn(columns, name) {
  const n = name.toLowerCase();
  return columns.find(c => !c.select && [c.key, c.title, ...(c.names || [])].some(k => String(k).toLowerCase() === n));
}
// The filter's terms, each a test of a run; and what could not be read.
function parseFilter(text, columns) {
  const tests = [], problems = [];
  for (const term of text.split(/[\s,]+/).filter(Boolean)) {
    const m = term.match(/^([A-Za-z_][\w*]*)(<=|>=|!=|=|<|>)(.*)$/);
    if (m) {
      const [, name, op, value] = m;
      const column = findColumn(columns, name);
      if (!column) { problems.push(`no column '${name}'`); continue; }
      if (value === "") { problems.push(`'${term}': a value after ${op}`); continue; }
      const n = numberOf(value);
      tests.push(r => {
        const v = column.value(r);
        if (v === null || v === undefined) return op === "!=";
        if (typeof v === "number" && n !== null) {
          if (op === "=") return sameNumber(v, n);
          if (op === "!=") return !sameNumber(v, n);
          return op === "<" ? v < n : op === "<=" ? v <= n || sameNumber(v, n) : op === ">" ? v > n : v >= n || sameNumber(v, n);
        }
        const s = String(v).toLowerCase(), w = value.toLowerCase();
        if (op === "=") return s === w;
        if (op === "!=") return s !== w;
        return op === "<" ? s < w : op === "<=" ? s <= w : op === ">" ? s > w : s >= w;
      });
      continue;
    }
    const n = numberOf(term);
    if (n !== null) {
      tests.push(r => columns.some(c => (c.parameter || c.key === "id") && sameNumber(c.value(r), n)));
      continue;
    }
    const w = term.toLowerCase();
    tests.push(r => (r.live ? "running" : r.status).toLowerCase().includes(w) || r.label.toLowerCase().includes(w));
  }
  return { tests, problems };
}

function filteredRuns(doc, columns) {
  const filter = document.getElementById("runs-filter").value;
  const { tests, problems } = parseFilter(filter, columns);
  document.getElementById("filter-problem").textContent = problems.join("; ");
  const sortColumn = columns.find(c => c.key === state.sort.key && !c.select) || columns[1];
  const runs = doc.runs.filter(r => tests.every(t => t(r)));
  runs.sort((a, b) => {
    const x = sortColumn.value(a), y = sortColumn.value(b);
    const order = x === y ? a.id - b.id : x === null ? 1 : y === null ? -1 : x < y ? -1 : 1;
    return state.sort.up ? order : -order;
  });
  return runs;
}

function renderRuns(doc) {
  state.runs = doc;
  const columns = runColumns(doc);
  const head = document.querySelector("#runs-table thead");
  const headRow = el("tr");
  for (const c of columns) {
    const th = el("th", { "data-key": c.key, title: c.tip || "" }, c.title +
      (state.sort.key === c.key ? (state.sort.up ? " ▲" : " ▼") : ""));
    if (c.sticky) th.classList.add("sticky");
    if (!c.select)
      th.addEventListener("click", () => {
        state.sort = { key: c.key, up: state.sort.key === c.key ? !state.sort.up : true };
        setParam("sort", c.key);
        setParam("desc", state.sort.up ? null : 1);
        renderRuns(state.runs);
      });
    headRow.append(th);
  }
  head.replaceChildren(headRow);
  const runs = filteredRuns(doc, columns);
  const selected = selection();
  const body = document.querySelector("#runs-table tbody");
  body.replaceChildren(...runs.map(r => {
    const tr = el("tr", { "data-run-id": r.id });
    tr.addEventListener("click", e => {
      if (e.target.tagName === "INPUT") return;
      location.hash = `run=${r.id}${params.toString() ? `?${params}` : ""}`;
    });
    for (const c of columns) {
      if (c.select) {
        const td = el("td", { "data-column": "select", class: "sticky" });
        const box = el("input", { type: "checkbox", "data-run-id": r.id });
        box.checked = selected.includes(r.id);
        box.addEventListener("change", () => {
          const now = new Set(selection());
          if (box.checked) now.add(r.id); else now.delete(r.id);
          setParam("sel", [...now].sort((a, b) => a - b).join(","));
        });
        td.append(box);
        tr.append(td);
        continue;
      }
      const v = c.value(r);
      let text = c.text ? v : num(v);
      if (c.key === "status" && r.live) text = `running, ${Math.round(100 * r.live.steady)}% to steady`;
      if (c.key === "total_strain") text += ` / ${num(r.max_strain)}`;
      if (c.error && v !== null) text += ` ± ${num(c.error(r), 2)}`;
      const attrs = { "data-column": c.key, "data-value": JSON.stringify(v) };
      if (c.key === "status") attrs.class = `text status-${r.live ? "running" : r.status}`;
      if (c.key === "status" && r.live) attrs.title = "the least complete of the stopping rule's conditions (strain, " +
        "steady window, independent samples, relative error): it can fall when a new check moves the transient cut";
      const td = el("td", attrs, text);
      if (c.sticky) td.classList.add("sticky");
      tr.append(td);
    }
    return tr;
  }));
  // The parameter columns stay in view when the table scrolls sideways: each sticks at the width of those before.
  let left = 0;
  columns.forEach((c, i) => {
    if (!c.sticky) return;
    const cells = [headRow.children[i], ...[...body.children].map(tr => tr.children[i])];
    for (const cell of cells) cell.style.left = `${left}px`;
    left += headRow.children[i].offsetWidth;
  });
  document.getElementById("runs-count").textContent = `${runs.length} of ${doc.runs.length} runs`;
  definitionList(document.getElementById("runs-definitions"), doc.quantities,
                 columns.filter(c => c.parameter).map(c => c.key));
}

function runsTable(doc) {
  const columns = runColumns(doc).filter(c => !c.select);
  const runs = filteredRuns(doc, runColumns(doc));
  const header = ["id", "label", ...columns.filter(c => c.parameter).map(c => c.key), "status", "total_strain",
                  "max_strain", "steady_state_start_strain",
                  ...doc.quantities.flatMap(q => [q, `${q}_err`])];
  const rows = runs.map(r => [r.id, r.label, ...columns.filter(c => c.parameter).map(c => r.parameters[c.key]),
                              r.status, r.total_strain, r.max_strain, r.steady_state_start_strain,
                              ...doc.quantities.flatMap(q => [r.results[q].mean, r.results[q].err])]);
  return { header, rows, runs };
}

// --------------------------------------------------------------------------------------------------- one run
function runDatasets(doc, name) {
  const strain = doc.series.strain, values = doc.series.values[name];
  const points = strain.map((x, i) => ({ x, y: values[i] })).filter(p => p.y !== null);
  const sets = [{ label: name, data: points, showLine: true, borderWidth: 1, pointRadius: 1 }];
  const result = doc.run.results[name];
  const cut = doc.run.steady_state_start_strain, end = strain.length ? strain[strain.length - 1] : null;
  if (cut !== null && end !== null && result && result.mean !== null) {
    // Black over the steady part: the mean, and dashed at mean +- error, over a shaded band between them.
    const line = (label, y, dash, width) => ({ label, data: [{ x: cut, y }, { x: end, y }], showLine: true,
                                               pointRadius: 0, borderColor: "#000", borderDash: dash, borderWidth: width });
    sets.push(line("steady mean", result.mean, [], 2), line("± error", result.mean + result.err, [4, 3], 1.5),
              line("", result.mean - result.err, [4, 3], 1.5));
    const ys = points.map(p => p.y);
    sets.push({ label: "transient cut", data: [{ x: cut, y: Math.min(...ys) }, { x: cut, y: Math.max(...ys) }],
                showLine: true, pointRadius: 0, borderColor: "#999", borderWidth: 1 });
  }
  return sets;
}

function renderRun(doc) {
  const run = doc.run;
  state.run = doc;
  document.getElementById("run-title").textContent = `run ${run.id}: ${run.label}`;
  const strain = run.live ? `${num(run.live.strain)} (running, ${Math.round(100 * run.live.steady)}% to steady)`
                          : num(run.total_strain);
  const source = { samples: "", checkpoint: "; series up to its last checkpoint", live: "; series from the session's memory",
                   none: "; no samples stored yet" }[doc.series.source] || "";
  const thinned = doc.series.every > 1 ? `; every ${doc.series.every}th stored sample` : "";
  document.getElementById("run-summary").textContent =
    `${run.status}; strain ${strain} of at most ${num(run.max_strain)}; ` +
    `steady from ${num(run.steady_state_start_strain)}; N = ${num(run.N)}, ${num(run.steps)} steps${source}${thinned}` +
    (run.error ? `; failed: ${run.error}` : "");
  // The run's own steady means with their standard errors.
  const means = document.getElementById("run-means");
  const head = el("tr");
  ["quantity", "steady mean ± standard error", "unit", "definition"].forEach(h => head.append(el("th", { class: "text" }, h)));
  means.replaceChildren(head, ...Object.keys(doc.series.values).map(name => {
    const r = run.results[name], q = quantityInfo(name);
    const tr = el("tr", { "data-quantity": name, "data-mean": JSON.stringify(r ? r.mean : null),
                          "data-err": JSON.stringify(r ? r.err : null) });
    tr.append(el("td", { class: "text" }, name), el("td", { class: "mean" }, pm(r)), el("td", { class: "text" }, q.unit),
              el("td", { class: "text" }, q.description));
    return tr;
  }));
  const box = document.getElementById("run-charts");
  if (state.runId !== run.id) {
    for (const chart of Object.values(state.runCharts)) chart.destroy();
    state.runCharts = {};
    box.replaceChildren();
    state.runId = run.id;
  }
  const zoom = document.getElementById("run-zoom").checked;
  Object.keys(doc.series.values).forEach((name, i) => {
    const sets = runDatasets(doc, name);
    sets[0].borderColor = sets[0].backgroundColor = SERIES_COLORS[i % SERIES_COLORS.length];
    const r = run.results[name];
    const cut = run.steady_state_start_strain, strain = doc.series.strain;
    const bands = r && r.mean !== null && cut !== null && strain.length
      ? [{ x0: cut, x1: strain[strain.length - 1], y0: r.mean - r.err, y1: r.mean + r.err, color: "rgba(255,193,7,0.55)" }] : [];
    const y = linearAxis(axisLabel(name));
    if (zoom && r && r.mean !== null && r.err > 0) { y.min = r.mean - 5 * r.err; y.max = r.mean + 5 * r.err; }
    const title = [`${name}: ${shortDescription(name)}`, r && r.mean !== null ? `steady mean ${pm(r)}` : "no steady mean yet"];
    const chart = state.runCharts[name];
    if (chart) {
      chart.data.datasets = sets;
      chart.options.plugins.bands.list = bands;
      chart.options.plugins.title.text = title;
      chart.options.scales.y = y;
      chart.update("none");
      return;
    }
    const canvas = chartBox(box, `chart-${name}`);
    state.runCharts[name] = new Chart(canvas, {
      type: "scatter", data: { datasets: sets },
      options: { animation: false, maintainAspectRatio: false,
                 plugins: { title: { display: true, text: title }, bands: { list: bands },
                            legend: { labels: { filter: item => item.text !== "" } } },
                 scales: { x: linearAxis("strain γ = γ̇ t"), y } } });
  });
}

// --------------------------------------------------------------------------------------------- the transition
function ctText(ct, crossings) {
  if (ct.value === null) return { text: "C_t: no crossing found", weak: false };
  const used = crossings.filter(c => c.used);
  const base = `C_t = ${num(ct.value)} ± ${num(ct.err, 2)} (${ct.crossings_used} crossing${ct.crossings_used === 1 ? "" : "s"})`;
  if (ct.crossings_used === 1) {
    const p = used.length ? used[0].probability : null;
    return { weak: true, text: `${base}: one crossing only, found in ${num(100 * p, 2)}% of the resamples; ` +
      (p !== null && p < 0.9 ? "the curves barely cross there (they coincide within their errors), so this is no transition point"
                             : "one pair of curves, no check of a common crossing") };
  }
  if (finite(ct.birge) && ct.birge > 2)
    return { weak: true, text: `${base}: the crossings disagree (Birge ratio ${num(ct.birge, 3)}), the curves do not cross at one C` };
  return { weak: false, text: base };
}

function renderTransition(doc) {
  const key = `${doc.study_id}/${doc.quantity}`;
  const box = document.getElementById("transition-families");
  if (state.transitionKey !== key || state.transitionCharts.length !== doc.families.length) {
    state.transitionCharts.forEach(c => c.destroy());
    state.transitionCharts = [];
    box.replaceChildren();
    state.transitionKey = key;
  }
  document.getElementById("transition-note").textContent =
    `${doc.points} grid points of study ${doc.study}; errors (one standard error) from ${doc.resamples} joint resamples`;
  document.getElementById("transition-definition").textContent =
    `${doc.quantity}: ${quantityInfo(doc.quantity).description}${quantityInfo(doc.quantity).unit !== "1"
      ? `, in ${quantityInfo(doc.quantity).unit}` : ""}. C: volume fraction; K*: dimensionless contact stiffness ` +
    `K_n / (rho D^3 gammadot^2). Error bars: one standard error of each point.`;
  if (!doc.families.length) { box.textContent = "No family of points with two or more K* values yet."; return; }
  doc.families.forEach((f, i) => {
    const fixed = Object.entries(f.fixed).filter(([k]) => ["restitution", "mu"].includes(k))
      .map(([k, v]) => `${k === "restitution" ? "e" : k} = ${num(v)}`).join(", ");
    const ct = f.C_t;
    const sets = f.curves.map((c, j) => ({ label: `K* = ${num(c.kstar)}`, showLine: true, borderWidth: 1.5,
      borderColor: SERIES_COLORS[j % SERIES_COLORS.length], backgroundColor: SERIES_COLORS[j % SERIES_COLORS.length],
      errorBars: true, data: c.C.map((x, k) => ({ x, y: c.mean[k], err: c.err[k] })) }));
    const all = f.curves.flatMap(c => c.mean).filter(y => y !== null);
    // Counts and ratios (unit 1: coordination, mu_eff) on a linear axis; stresses and energies on decades.
    const logarithmic = quantityInfo(doc.quantity).unit !== "1" && spansDecades(all);
    const shown = ctText(ct, f.crossings);
    if (ct.value !== null && all.length)
      sets.push({ label: shown.weak ? "C_t (weak)" : "C_t ± error", data: [{ x: ct.value, y: Math.min(...all) },
                  { x: ct.value, y: Math.max(...all) }], showLine: true, pointRadius: 0, borderColor: "#000",
                  borderDash: [5, 4] });
    const bands = ct.value !== null && finite(ct.err)
      ? [{ x0: ct.value - ct.err, x1: ct.value + ct.err, color: shown.weak ? "rgba(198,40,40,0.10)" : "rgba(0,0,0,0.12)" }] : [];
    const y = logarithmic ? logAxis(axisLabel(doc.quantity)) : linearAxis(axisLabel(doc.quantity));
    let section = document.getElementById(`family-${i}`);
    if (!section) {
      section = el("div", { id: `family-${i}` });
      section.append(el("h2"), el("p", { class: "ct", id: `ct-${i}` }), el("p", { class: "hint ct-errors", id: `ct-errors-${i}` }));
      const canvas = chartBox(section, `transition-${i}`, true);
      section.append(el("h3", {}, "crossings"), el("table", { class: "crossings" }),
                     el("h3", {}, "K* exponents d ln y / d ln K* per C, with their regimes"),
                     el("table", { class: "exponents", id: `exponents-${i}` }));
      box.append(section);
      state.transitionCharts[i] = new Chart(canvas, { type: "scatter", data: { datasets: sets },
        options: { animation: false, maintainAspectRatio: false,
                   plugins: { title: { display: true, text: `${doc.quantity}(C) for each K*: ${shortDescription(doc.quantity)}` },
                              bands: { list: bands } },
                   scales: { x: linearAxis("C (volume fraction)"), y } } });
    } else {
      const chart = state.transitionCharts[i];
      chart.data.datasets = sets;
      chart.options.plugins.bands.list = bands;
      chart.options.scales.y = y;
      chart.update("none");
    }
    section.querySelector("h2").textContent =
      `family ${fixed}: ${f.points} points, K* = ${f.kstar.map(k => num(k)).join(", ")}`;
    const ctLine = section.querySelector(".ct");
    ctLine.textContent = shown.text;
    ctLine.classList.toggle("weak", shown.weak);
    ctLine.dataset.value = JSON.stringify(ct.value);
    ctLine.dataset.err = JSON.stringify(ct.err);
    ctLine.dataset.weak = JSON.stringify(shown.weak);
    section.querySelector(".ct-errors").textContent = ct.value === null ? "" :
      `error breakdown: statistical ± ${num(ct.err_statistical, 2)} (joint resamples), interpolation model ± ` +
      `${num(ct.err_model, 2)}, in quadrature and scaled by max(1, Birge ratio ${num(ct.birge, 3)}) = ± ${num(ct.err, 2)}; ` +
      `the crossings' spread ${num(ct.spread, 2)}; as if the pairs were independent ± ${num(ct.err_independent, 2)}`;
    const table = (selector, header, rows) => {
      const t = section.querySelector(selector);
      const head = el("tr");
      header.forEach(h => head.append(el("th", {}, h)));
      t.replaceChildren(head, ...rows.map(cells => {
        const tr = el("tr");
        cells.forEach(c => tr.append(el("td", {}, c)));
        return tr;
      }));
    };
    table(".crossings", ["K* a", "K* b", "C ± error", "statistical", "model", "probability", "used"],
          f.crossings.map(c => [num(c.kstar_a), num(c.kstar_b), `${num(c.C)} ± ${num(c.C_err, 2)}`,
                                num(c.C_err_statistical, 2), num(c.C_err_model, 2), num(c.probability, 2),
                                c.used ? "yes" : "no"]));
    renderExponents(section.querySelector(".exponents"), f, doc.quantity);
  });
}

// One row per C, one column per quantity: "exponent ± err" and the regime it matches. The cells carry the
// API's numbers (data-*), which the browser test compares.
function renderExponents(table, family, quantity) {
  const quantities = EXPONENT_QUANTITIES.concat(EXPONENT_QUANTITIES.includes(quantity) ? [] : [quantity])
    .filter(q => family.slopes[q]);
  const Cs = [...new Set(quantities.flatMap(q => family.slopes[q].map(s => s.C)))].sort((a, b) => a - b);
  const head = el("tr");
  head.append(el("th", {}, "C"), ...quantities.map(q => el("th", {}, q)));
  table.replaceChildren(head, ...Cs.map(C => {
    const tr = el("tr", { "data-c": JSON.stringify(C) });
    tr.append(el("td", {}, num(C)));
    for (const q of quantities) {
      const s = family.slopes[q].find(x => x.C === C);
      const td = el("td", { "data-quantity": q });
      if (s) {
        Object.assign(td.dataset, { exponent: JSON.stringify(s.exponent), err: JSON.stringify(s.exponent_err),
                                    regime: JSON.stringify(s.regime) });
        td.append(el("span", { class: "exponent" }, `${num(s.exponent, 3)} ± ${num(s.exponent_err, 2)}`));
        if (s.regime) td.append(" ", el("span", { class: `regime regime-${s.regime}` }, s.regime));
      } else {
        td.textContent = "–";
      }
      tr.append(td);
    }
    return tr;
  }));
}

// ---------------------------------------------------------------------------------------------- sensitivity
// For each parameter varied alone around the reference state: each indicator at each value, and its trend, in
// a table and a chart of each indicator over its value at the reference (error bars: one standard error).
function renderSensitivity(doc) {
  const box = document.getElementById("sensitivity");
  const ref = doc.reference;
  const note = document.getElementById("sensitivity-note");
  note.textContent = `around the study's base: C = ${num(ref.C)}, K* = ${num(ref.kstar)}, e = ${num(ref.restitution)}, ` +
    `mu = ${num(ref.mu)}` + (doc.reference_found ? "" : " (no finished run there yet)");
  state.sensitivityCharts.forEach(c => c.destroy());
  state.sensitivityCharts = [];
  if (!doc.parameters.length) {
    box.replaceChildren(el("p", { class: "hint" }, "No parameter varied alone around the reference state yet."));
    return;
  }
  box.replaceChildren(...doc.parameters.map((p, pi) => {
    const part = el("div", { class: "sensitivity-parameter", "data-parameter": p.parameter });
    part.append(el("h3", {}, `${p.parameter} (reference ${num(p.reference_value)})`));
    const table = el("table", { class: "sensitivity-table" });
    const head = el("tr");
    head.append(el("th", { class: "text" }, "indicator"),
                ...p.values.map(v => el("th", v === p.reference_value ? { class: "reference" } : {}, num(v))),
                el("th", { class: "text" }, "trend"));
    table.append(head);
    for (const [name, ind] of Object.entries(p.indicators)) {
      const tr = el("tr", { "data-indicator": name });
      tr.append(el("td", { class: "text" }, name));
      ind.mean.forEach((m, k) => tr.append(el("td", { "data-mean": JSON.stringify(m), "data-err": JSON.stringify(ind.err[k]) },
                                               pm({ mean: m, err: ind.err[k] }))));
      tr.append(el("td", { class: `text trend trend-${ind.trend}`, "data-trend": ind.trend }, ind.trend));
      table.append(tr);
    }
    part.append(table);
    const at = p.values.indexOf(p.reference_value);
    const sets = Object.entries(p.indicators).map(([name, ind], j) => {
      const r = at >= 0 ? ind.mean[at] : null;
      return { label: name, showLine: true, errorBars: true, borderColor: SERIES_COLORS[j % SERIES_COLORS.length],
               backgroundColor: SERIES_COLORS[j % SERIES_COLORS.length],
               data: p.values.map((v, k) => (r && ind.mean[k] !== null
                 ? { x: v, y: ind.mean[k] / r, err: ind.err[k] !== null ? Math.abs(ind.err[k] / r) : null } : null))
                 .filter(Boolean) };
    });
    const canvas = chartBox(part, `sensitivity-${pi}`);
    state.sensitivityCharts.push(new Chart(canvas, { type: "scatter", data: { datasets: sets },
      options: { animation: false, maintainAspectRatio: false,
                 plugins: { title: { display: true, text: `each indicator over its value at ${p.parameter} = ${num(p.reference_value)}` } },
                 scales: { x: spansDecades(p.values) ? logAxis(parameterLabel(p.parameter)) : linearAxis(parameterLabel(p.parameter)),
                           y: linearAxis("indicator / indicator at the reference") } } }));
    return part;
  }));
  if (state.quantities) {
    const dl = document.getElementById("indicator-definitions");
    dl.replaceChildren();
    for (const i of state.quantities.indicators)
      dl.append(el("dt", {}, i.name), el("dd", {}, `${i.definition}${i.unit !== "1" ? `, in ${i.unit}` : ""}: ` +
                                                    quantityInfo(i.name.split("/")[0]).description));
  }
}

// ----------------------------------------------------------------------------------------------- explore
function varyingParameters(doc) {
  return doc.parameters.filter(p => p.role !== "bookkeeping" && new Set(doc.runs.map(r => r.parameters[p.column])).size > 1)
    .map(p => p.column);
}
function fillSelect(select, values, labels, wanted) {
  if ([...select.options].map(o => o.value).join() !== values.join())
    select.replaceChildren(...values.map((v, i) => el("option", { value: v }, labels[i])));
  if (wanted !== null && values.includes(wanted)) select.value = wanted;
  return select.value;
}
function upsertChart(id, config) {
  const old = state.charts[id];
  if (old) old.destroy();
  state.charts[id] = new Chart(document.getElementById(id), config);
  return state.charts[id];
}

function renderExplore(doc) {
  const parameters = varyingParameters(doc);
  const note = document.getElementById("explore-note");
  if (!parameters.length || !doc.runs.length) { note.textContent = "No parameter varies between the runs yet."; return; }
  const y = fillSelect(document.getElementById("explore-y"), doc.quantities,
                       doc.quantities.map(q => `${q}: ${shortDescription(q)}`), params.get("y") || "P");
  const x = fillSelect(document.getElementById("explore-x"), parameters, parameters.map(parameterLabel),
                       params.get("x") || parameters[0]);
  const groupChoices = ["family", "none", ...parameters.filter(p => p !== x)];
  const group = fillSelect(document.getElementById("explore-group"), groupChoices,
                           ["family (every other parameter)", "nothing", ...parameters.filter(p => p !== x).map(parameterLabel)],
                           params.get("group") || "family");
  const others = group === "family" ? parameters.filter(p => p !== x) : group === "none" ? [] : [group];
  const groups = new Map();
  for (const r of doc.runs) {
    const m = r.results[y];
    if (!m || m.mean === null) continue;
    const key = others.map(p => `${parameterInfo(p).key} = ${num(r.parameters[p])}`).join(", ") || "all runs";
    if (!groups.has(key)) groups.set(key, []);
    groups.get(key).push({ x: r.parameters[x], y: m.mean, err: m.err, run: r.id });
  }
  const sets = [...groups.entries()].map(([label, data], j) => ({
    label, data: data.sort((a, b) => a.x - b.x), showLine: true, errorBars: true, borderWidth: 1.5,
    borderColor: SERIES_COLORS[j % SERIES_COLORS.length], backgroundColor: SERIES_COLORS[j % SERIES_COLORS.length] }));
  const xs = doc.runs.map(r => r.parameters[x]), ys = sets.flatMap(s => s.data.map(d => d.y));
  note.textContent = `${ys.length} finished runs with ${y}, in ${sets.length} group${sets.length === 1 ? "" : "s"}; ` +
    `error bars: one standard error; logarithmic axes where the values are positive and span a decade or more. ` +
    `${y}: ${quantityInfo(y).description}.`;
  upsertChart("explore-chart", { type: "scatter", data: { datasets: sets },
    options: { animation: false, maintainAspectRatio: false,
               plugins: { title: { display: true, text: `${y} against ${parameterInfo(x).key}` },
                          tooltip: { callbacks: { label: c => `run ${c.raw.run}: ${num(c.raw.y)} ± ${num(c.raw.err, 2)}` } } },
               scales: { x: spansDecades(xs) ? logAxis(parameterLabel(x)) : linearAxis(parameterLabel(x)),
                         y: quantityInfo(y).unit !== "1" && spansDecades(ys) ? logAxis(axisLabel(y)) : linearAxis(axisLabel(y)) } } });
}

// Parallel coordinates: one vertical axis per varied parameter and one for the result, each scaled to its own
// range (logarithmically where it spans decades); one line per run, coloured by the result.
const axisRangePlugin = {
  id: "axisRanges",
  afterDraw(chart, args, options) {
    if (!options || !options.ranges) return;
    const ctx = chart.ctx, x = chart.scales.x, area = chart.chartArea;
    ctx.save();
    ctx.fillStyle = "#333";
    ctx.font = "11px sans-serif";
    ctx.textAlign = "center";
    options.ranges.forEach((r, i) => {
      const px = x.getPixelForValue(i);
      ctx.strokeStyle = "#999";
      ctx.beginPath(); ctx.moveTo(px, area.top); ctx.lineTo(px, area.bottom); ctx.stroke();
      ctx.fillText(r.high, px, area.top - 4);
      ctx.fillText(r.low, px, area.bottom + 24);
    });
    ctx.restore();
  },
};
if (window.Chart) Chart.register(axisRangePlugin);
function colorRamp(t) {
  // dark blue, teal, yellow: readable in grey too
  const stops = [[33, 49, 140], [34, 150, 140], [240, 200, 30]];
  const s = Math.max(0, Math.min(1, t)) * 2, i = Math.min(1, Math.floor(s)), f = s - i;
  const c = stops[i].map((v, k) => Math.round(v + f * (stops[i + 1][k] - v)));
  return `rgb(${c.join(",")})`;
}
function renderParallel(doc) {
  const parameters = varyingParameters(doc);
  const note = document.getElementById("parallel-note");
  if (!parameters.length) { note.textContent = "No parameter varies between the runs yet."; return; }
  const color = fillSelect(document.getElementById("parallel-color"), doc.quantities,
                           doc.quantities.map(q => `${q}: ${shortDescription(q)}`), params.get("color") || "P");
  const runs = doc.runs.filter(r => r.results[color] && r.results[color].mean !== null);
  const axes = [...parameters.map(p => ({ label: parameterInfo(p).key, value: r => r.parameters[p] })),
                { label: color, value: r => r.results[color].mean }];
  const scaled = axes.map(a => {
    const v = runs.map(a.value).filter(finite);
    const log = spansDecades(v);
    const f = log ? Math.log10 : (t => t);
    const lo = Math.min(...v.map(f)), hi = Math.max(...v.map(f));
    return { scale: t => (hi > lo ? (f(t) - lo) / (hi - lo) : 0.5), low: num(Math.min(...v), 3), high: num(Math.max(...v), 3),
             log };
  });
  const last = scaled[scaled.length - 1];
  const sets = runs.map(r => ({ label: `run ${r.id}`, run: r.id, data: axes.map((a, i) => scaled[i].scale(a.value(r))),
                                borderColor: colorRamp(last.scale(r.results[color].mean)), borderWidth: 1.5, pointRadius: 2,
                                backgroundColor: colorRamp(last.scale(r.results[color].mean)) }));
  note.textContent = `${runs.length} runs; each axis from its least (bottom) to its greatest value (top)` +
    `${scaled.some(s => s.log) ? ", logarithmic on " + axes.filter((a, i) => scaled[i].log).map(a => a.label).join(", ") : ""}; ` +
    `colour: ${color} from ${last.low} (blue) to ${last.high} (yellow).`;
  upsertChart("parallel-chart", { type: "line", data: { labels: axes.map(a => a.label), datasets: sets },
    options: { animation: false, maintainAspectRatio: false, layout: { padding: { top: 16 } },
               plugins: { legend: { display: false }, axisRanges: { ranges: scaled },
                          title: { display: true, text: `the runs' parameters, coloured by ${color}`, padding: { bottom: 24 } } },
               scales: { y: { min: 0, max: 1, ticks: { display: false }, grid: { display: false } },
                         x: { ticks: { padding: 18 } } } } });
}

// The series of the selected runs (the runs table's boxes, or sel= in the URL) on one chart.
async function renderOverlay() {
  const ids = selection();
  const note = document.getElementById("overlay-note");
  if (!ids.length) { note.textContent = "Select runs in the runs table (their boxes) to overlay their series."; return; }
  const docs = [];
  for (const id of ids) {
    try {
      docs.push(await api(`/api/run?id=${id}`));
    } catch (e) {
      note.textContent = `run ${id}: ${e.message}`;
    }
  }
  if (!docs.length) return;
  const names = Object.keys(docs[0].series.values);
  const q = fillSelect(document.getElementById("overlay-quantity"), names, names.map(n => `${n}: ${shortDescription(n)}`),
                       params.get("q") || "P");
  const sets = docs.map((d, j) => ({
    label: `run ${d.run.id}: ${d.run.label}` + (d.run.results[q] ? ` (${pm(d.run.results[q])})` : ""), showLine: true,
    pointRadius: 0, borderWidth: 1, borderColor: SERIES_COLORS[j % SERIES_COLORS.length],
    data: d.series.strain.map((x, i) => ({ x, y: d.series.values[q][i] })).filter(p => p.y !== null) }));
  note.textContent = `${docs.length} runs; the legend gives each run's steady mean ± standard error.`;
  upsertChart("overlay-chart", { type: "scatter", data: { datasets: sets },
    options: { animation: false, maintainAspectRatio: false,
               plugins: { title: { display: true, text: `${q}: ${shortDescription(q)}` } },
               scales: { x: linearAxis("strain γ = γ̇ t"), y: linearAxis(axisLabel(q)) } } });
}

// ------------------------------------------------------------------------------------------------ polling
let polling = false;
async function refresh() {
  if (polling) return;
  polling = true;
  const connection = document.getElementById("connection");
  try {
    const v = view();
    writeUrl();
    for (const name of VIEWS) document.getElementById(`view-${name}`).hidden = name !== v.name;
    if (!state.quantities) {
      const q = await api("/api/quantities");
      q.byName = Object.fromEntries(q.quantities.map(x => [x.name, x]));
      state.quantities = q;
    }
    if (params.get("study") && state.study === null) state.study = Number(params.get("study"));
    const studyDoc = await api(state.study === null ? "/api/study" : `/api/study?study=${state.study}`);
    state.database = studyDoc.database;
    renderStudy(studyDoc);
    if (state.study !== null && params.get("study") !== String(state.study)) setParam("study", state.study);
    let message = "";
    if (v.name === "study" && state.study !== null) {
      state.runs = await api(`/api/runs?study=${state.study}`);  // the timeline's colours
      renderProvenance(await api(`/api/provenance?study=${state.study}`));
    }
    if (v.name === "runs" && state.study !== null) renderRuns(await api(`/api/runs?study=${state.study}`));
    if (v.name === "run") {
      if (!(v.id > 0)) message = "No run named: the link should end in #run=ID.";
      else if (state.missingRun === v.id) message = `There is no run ${v.id} in this database.`;
      else {
        try {
          renderRun(await api(`/api/run?id=${v.id}`));
        } catch (e) {
          if (e.status !== 404) throw e;
          state.missingRun = v.id;  // asked once: a run that does not exist is not asked for again
          message = `There is no run ${v.id} in this database.`;
        }
      }
      document.getElementById("view-run").hidden = message !== "";
    }
    if (v.name === "transition" && state.study !== null) {
      const select = document.getElementById("transition-quantity");
      if (params.get("quantity")) select.value = params.get("quantity");
      renderTransition(await api(`/api/transition?study=${state.study}&quantity=${select.value}`));
      renderSensitivity(await api(`/api/sensitivity?study=${state.study}`));
    }
    if ((v.name === "explore" || v.name === "parallel") && state.study !== null) {
      const doc = await api(`/api/runs?study=${state.study}&quantities=all`);
      if (v.name === "explore") renderExplore(doc); else renderParallel(doc);
    }
    if (v.name === "overlay") await renderOverlay();
    showMessage(message);
    connection.textContent = REPORT ? `report written ${REPORT.written}` : `updated ${new Date().toLocaleTimeString()}`;
    connection.className = "";
  } catch (e) {
    connection.textContent = `not updated: ${e.message}`;
    connection.className = "lost";
  } finally {
    polling = false;
  }
}

async function setUpStop() {
  if (REPORT) return;
  const control = await api("/api/control");
  const button = document.getElementById("stop-button");
  button.hidden = !control.stop;
  button.addEventListener("click", async () => {
    const token = window.prompt("Stop the study: the token that `shearstudy run --serve` printed");
    if (!token) return;
    const response = await fetch("/api/stop", { method: "POST", headers: { "X-Stop-Token": token } });
    const body = await response.json();
    window.alert(response.ok ? "Stopping: running runs checkpoint and the study ends." : body.error);
  });
}

function main() {
  readHash();
  if (REPORT) state.study = REPORT.study_id;
  if (params.get("sort")) state.sort = { key: params.get("sort"), up: params.get("desc") !== "1" };
  if (params.get("filter")) document.getElementById("runs-filter").value = params.get("filter");
  window.addEventListener("hashchange", () => { readHash(); refresh(); });
  document.getElementById("study-select").addEventListener("change", e => {
    state.study = Number(e.target.value);
    setParam("study", state.study);
    refresh();
  });
  document.getElementById("runs-filter").addEventListener("input", e => {
    setParam("filter", e.target.value.trim());
    if (state.runs) renderRuns(state.runs);
  });
  document.getElementById("transition-quantity").addEventListener("change", e => { setParam("quantity", e.target.value); refresh(); });
  for (const [id, name] of [["explore-y", "y"], ["explore-x", "x"], ["explore-group", "group"], ["parallel-color", "color"],
                            ["overlay-quantity", "q"]])
    document.getElementById(id).addEventListener("change", e => { setParam(name, e.target.value); refresh(); });
  document.getElementById("run-zoom").addEventListener("change", () => state.run && renderRun(state.run));
  document.getElementById("alert-close").addEventListener("click", () => { document.getElementById("alert").hidden = true; });
  document.getElementById("runs-csv").addEventListener("click", () => {
    if (!state.runs) return;
    const t = runsTable(state.runs);
    download(`runs-study-${state.study}.csv`, "text/csv", csv(t.header, t.rows));
  });
  document.getElementById("runs-json").addEventListener("click", () => {
    if (!state.runs) return;
    const t = runsTable(state.runs);
    download(`runs-study-${state.study}.json`, "application/json",
             JSON.stringify({ filter: document.getElementById("runs-filter").value, parameters: state.runs.parameters,
                              quantities: state.runs.quantities, runs: t.runs }, null, 1));
  });
  document.getElementById("runs-overlay").addEventListener("click", () => { location.hash = `overlay?${params}`; });
  document.getElementById("series-csv").addEventListener("click", () => {
    const d = state.run;
    if (!d) return;
    const names = Object.keys(d.series.values);
    download(`run-${d.run.id}-series.csv`, "text/csv",
             csv(["strain", ...names], d.series.strain.map((x, i) => [x, ...names.map(n => d.series.values[n][i])])));
  });
  document.getElementById("series-json").addEventListener("click", () => {
    const d = state.run;
    if (d) download(`run-${d.run.id}-series.json`, "application/json", JSON.stringify(d, null, 1));
  });
  setUpStop().catch(() => {});
  refresh();
  if (!REPORT) setInterval(refresh, POLL_MS);
}

if (document.readyState === "loading") document.addEventListener("DOMContentLoaded", main);
else main();
