// The live bench (#/bench): sliders for the damper design; every change is recomputed by
// POST /api/v1/preview (the lumped model, run at once, nothing stored) and redrawn while
// the slider moves: the verdicts, the metrics and the case page's charts. With the
// tolerance band on, the preview runs every corner of the tolerance box and the charts
// shade the spread; the verdict is then the worst scenario's.
//
// Requests are coalesced: one is in flight at a time, and while it runs only the latest
// design waits to be sent. Results are numbered, and one older than a result already
// shown is never drawn. The design lives in the URL (#/bench?path=value&…, SI values of
// the fields that differ from the reference case).

import { api, fieldErrorSummary, problemText } from './api.js';
import { LAUNCH_CHARTS, launchChartData, timeChart } from './charts.js';
import { fmt, getPath, h, replace, setPath } from './dom.js';
import { defaultStudy, openStudyDraft } from './studies.js';

/** Display unit ↔ SI, exact for the decimal steps of the sliders. */
const TO_SI = {
  mm: [(v) => v / 1e3, (si) => si * 1e3],
  ms: [(v) => v / 1e3, (si) => si * 1e3],
  bar: [(v) => v * 1e5, (si) => si / 1e5],
  kg: [(v) => v, (si) => si],
};
const toSI = (v, unit) => TO_SI[unit][0](v);
const fromSI = (si, unit) => Number(TO_SI[unit][1](si).toPrecision(10));

/** The sliders: case path, label, display unit, range and step in that unit. `trigger`:
 *  shown only while RV2 re-opens on that trigger. */
export const SLIDERS = [
  { path: 'control.braking_length', label: 'Braking length (reed switch)', unit: 'mm', min: 50, max: 4000, step: 10 },
  { path: 'valves.rv1.diameter', label: 'RV1 diameter', unit: 'mm', min: 5, max: 80, step: 0.5 },
  { path: 'valves.rv2.diameter', label: 'RV2 diameter', unit: 'mm', min: 10, max: 100, step: 0.5 },
  { path: 'valves.supply.diameter', label: 'Supply valve diameter', unit: 'mm', min: 10, max: 100, step: 0.5 },
  { path: 'control.rv2_reopen.time', label: 'RV2 re-opens after the switch', unit: 'ms', min: 0, max: 300, step: 1, trigger: 'delay' },
  { path: 'control.rv2_reopen.braking_length', label: 'RV2 re-opens before the end', unit: 'mm', min: 10, max: 4000, step: 10, trigger: 'position' },
  { path: 'receiver.pressure', label: 'Receiver pressure (abs.)', unit: 'bar', min: 2, max: 16, step: 0.1 },
  { path: 'mechanics.uav_mass', label: 'UAV mass', unit: 'kg', min: 5, max: 120, step: 0.5 },
  { path: 'valves.supply.delay', label: 'Supply valve delay', unit: 'ms', min: 0, max: 60, step: 0.5 },
  { path: 'valves.rv1.delay', label: 'RV1 delay', unit: 'ms', min: 0, max: 60, step: 0.5 },
  { path: 'valves.rv2.delay', label: 'RV2 delay', unit: 'ms', min: 0, max: 60, step: 0.5 },
];

const TRIGGER_PATH = 'control.rv2_reopen.trigger';
const TRIGGERS = [
  ['stop', 'at the first stop'], ['delay', 'a time after the switch'],
  ['position', 'at a position'], ['never', 'never'],
];
/** The value a trigger's own field starts from when it is chosen (SI). */
const TRIGGER_DEFAULTS = { delay: ['time', 0.05], position: ['braking_length', 0.3] };

/** The tolerance box of the band: valve delays and receiver pressure, ± percent. */
const TOLERANCES = [
  { key: 'tol.delay', label: 'valve delays ±', paths: ['valves.supply.delay', 'valves.rv1.delay', 'valves.rv2.delay'], percent: 10 },
  { key: 'tol.receiver', label: 'receiver pressure ±', paths: ['receiver.pressure'], percent: 2 },
];

/** Rows of each scenario's series: enough for a band, a fraction of the bytes. */
const BAND_ROWS = 250;

/** The metrics shown: name, label, display unit. */
const METRICS = [
  ['uav_exit_speed', 'UAV exit speed', 'mps'], ['impact_speed', 'Impact speed', 'mps'],
  ['bounce_back', 'Bounce back', 'mm'], ['peak_cushion_pressure', 'Peak cushion pressure', 'bar'],
  ['peak_overload_launch_g', 'Peak overload (launch)', 'g'],
  ['peak_overload_after_release_g', 'Peak overload (after release)', 'g'],
  ['release_time', 'Release', 'ms'], ['switch_time', 'Reed switch', 'ms'],
  ['peak_rod_speed', 'Peak rod speed', 'mps'], ['min_drive_pressure_after_switch', 'Min drive pressure after switch', 'bar'],
  ['final_position', 'Final position', 'mm'], ['air_used', 'Air used', 'kg'],
];

const CONSTRAINTS = [['impact_speed', 'Impact speed', 'mps'], ['bounce_back', 'Bounce back', 'mm'], ['max_pressure', 'Max pressure', 'bar']];

/** The bench's state in the URL: the fields that differ from `reference`, SI. */
export function designQuery(design, reference, band) {
  const q = new URLSearchParams();
  const trigger = getPath(design, TRIGGER_PATH);
  if (trigger !== getPath(reference, TRIGGER_PATH)) q.set(TRIGGER_PATH, trigger);
  for (const s of SLIDERS) {
    const v = getPath(design, s.path);
    if (v !== undefined && v !== getPath(reference, s.path)) q.set(s.path, String(v));
  }
  if (band.on) q.set('band', '1');
  for (const t of TOLERANCES) if (band[t.key] !== t.percent) q.set(t.key, String(band[t.key]));
  return q.toString();
}

/** Apply a URL's query to a copy of the reference case; returns {design, band, ignored}. */
export function designFromQuery(reference, query) {
  const design = structuredClone(reference);
  const band = { on: false };
  for (const t of TOLERANCES) band[t.key] = t.percent;
  const ignored = [];
  const q = new URLSearchParams(query);
  const trigger = q.get(TRIGGER_PATH);
  if (trigger) setTrigger(design, trigger);
  for (const [key, value] of q) {
    const number = Number(value);
    if (key === TRIGGER_PATH) continue;
    if (key === 'band') band.on = value === '1';
    else if (key in band && Number.isFinite(number)) band[key] = number;
    else if (SLIDERS.some((s) => s.path === key) && value !== '' && Number.isFinite(number)) setPath(design, key, number);
    else ignored.push(key);
  }
  return { design, band, ignored };
}

function setTrigger(design, trigger) {
  const reopen = { trigger };
  const own = TRIGGER_DEFAULTS[trigger];
  const previous = design.control.rv2_reopen || {};
  if (own) reopen[own[0]] = previous.trigger === trigger ? previous[own[0]] : own[1];
  design.control.rv2_reopen = reopen;
}

/** The robustness block of the band: a box of ± percent around each toleranced value. */
export function robustnessOf(design, band) {
  const parameters = [];
  for (const t of TOLERANCES) {
    const f = band[t.key] / 100;
    if (!(f > 0)) continue;
    for (const path of t.paths) {
      const v = getPath(design, path);
      if (typeof v === 'number' && v > 0) parameters.push({ path, lower: v * (1 - f), upper: v * (1 + f) });
    }
  }
  return parameters.length ? { parameters, scenarios: 'corners' } : null;
}

/** Linear interpolation of a sorted time series at each of `times`. */
function resample(ts, vs, times) {
  const out = new Float64Array(times.length);
  let k = 0;
  for (let j = 0; j < times.length; j += 1) {
    const t = times[j];
    while (k < ts.length - 2 && ts[k + 1] < t) k += 1;
    const t0 = ts[k];
    const t1 = ts[k + 1] ?? t0;
    const w = t1 > t0 ? Math.min(1, Math.max(0, (t - t0) / (t1 - t0))) : 0;
    out[j] = vs[k] + w * ((vs[k + 1] ?? vs[k]) - vs[k]);
  }
  return out;
}

/** Per chart, per series: the spread {lo, hi} of every scenario on the nominal times. */
export function scenarioBands(nominal, scenarios) {
  const times = nominal.t;
  return LAUNCH_CHARTS.map((spec) => spec.series.map((s) => {
    const f = s.factor || 1;
    const lo = new Float64Array(times.length).fill(Infinity);
    const hi = new Float64Array(times.length).fill(-Infinity);
    for (const sc of scenarios) {
      const values = resample(sc.series.t, sc.series[s.column], times);
      for (let j = 0; j < times.length; j += 1) {
        const v = values[j] * f;
        if (v < lo[j]) lo[j] = v;
        if (v > hi[j]) hi[j] = v;
      }
    }
    return { lo, hi };
  }));
}

export function renderBench(root, _param, ctx) {
  const view = benchView();
  replace(root, view.element);
  let reference = null;
  let design = null;
  let band = null;
  let alive = true;
  ctx.onLeave(() => { alive = false; view.destroy(); });

  // --- requests: one in flight, only the latest waiting ---------------------------------
  let seq = 0;
  let shownSeq = 0;
  let inFlight = false;
  let pending = null;
  // counts and times (ms) for the status line and the browser test: input to redraw,
  // request to answer, and the solve on the server
  const stats = { requests: 0, shown: 0, stale: 0, timings: [], answers: [], solves: [] };
  window.__bench = stats;

  function recompute() {
    seq += 1;
    pending = { seq, design: structuredClone(design), band: { ...band }, at: performance.now() };
    if (!inFlight) sendNext();
  }

  async function sendNext() {
    const job = pending;
    pending = null;
    if (!job || !alive) return;
    inFlight = true;
    stats.requests += 1;
    const body = { case: job.design };
    const robustness = job.band.on ? robustnessOf(job.design, job.band) : null;
    if (robustness) Object.assign(body, { robustness, scenario_rows: BAND_ROWS });
    const sent = performance.now();
    const res = await api('/api/v1/preview', { method: 'POST', body });
    const answered = performance.now();
    if (!alive) return;
    if (res.status === 429) { // the service is busy: retry the latest design shortly
      if (!pending) pending = job;
      setTimeout(sendNext, 200);
      return;
    }
    inFlight = false;
    if (job.seq > shownSeq) {
      shownSeq = job.seq;
      if (res.ok) {
        view.show(res.body);
        stats.shown += 1;
        stats.answers.push(answered - sent);
        stats.solves.push(res.body.wall_time_s * 1e3);
        requestAnimationFrame(() => {
          const ms = performance.now() - job.at;
          stats.timings.push(ms);
          view.status(`${robustness ? `${res.body.robust.scenarios.length} scenarios` : '1 run'} · server ${Math.round(answered - sent)} ms · input to redraw ${Math.round(ms)} ms`);
        });
      } else {
        view.invalid(res);
      }
    } else {
      stats.stale += 1;
    }
    if (pending) sendNext();
  }

  // --- the design ---------------------------------------------------------------------
  function changed() {
    const query = designQuery(design, reference, band);
    history.replaceState(null, '', query ? `#/bench?${query}` : '#/bench');
    recompute();
  }

  async function start() {
    const res = await api('/api/v1/example');
    if (!alive) return;
    if (!res.ok) {
      view.status(`Could not load the reference case: ${problemText(res)}`, true);
      return;
    }
    reference = res.body;
    const query = location.hash.split('?')[1] || '';
    const loaded = designFromQuery(reference, query);
    ({ design, band } = loaded);
    if (loaded.ignored.length) view.status(`ignored in the link: ${loaded.ignored.join(', ')}`, true);
    view.bind({
      design: () => design,
      band: () => band,
      set(path, value) {
        if (path === TRIGGER_PATH) {
          setTrigger(design, value);
          view.fill(); // shows the trigger's own slider, at its value
        } else {
          setPath(design, path, value);
        }
        changed();
      },
      setBand(key, value) {
        band[key] = value;
        changed();
      },
      reset() {
        design = structuredClone(reference);
        view.fill();
        changed();
      },
    });
    view.fill();
    recompute();
  }
  start();
}

/** The page's elements and how they are updated. */
function benchView() {
  const sliders = h('div', { class: 'bench-sliders', id: 'bench-sliders' });
  const bandBox = h('div', { class: 'bench-band', id: 'bench-band' });
  const statusLine = h('span', { class: 'muted small', id: 'bench-status' });
  const message = h('div', { class: 'message', id: 'bench-message' });
  const keepResult = h('span', { id: 'bench-keep-result', class: 'small' });
  const verdicts = h('section', { class: 'verdicts', id: 'bench-verdicts' });
  const metrics = h('section', { class: 'panel metrics', id: 'bench-metrics' });
  const chartBox = h('div', { class: 'charts', id: 'bench-charts' });
  const results = h('div', { class: 'bench-results grow' }, verdicts, metrics, h('div', { class: 'panel' }, chartBox));
  const controls = new Map(); // path → {row, range, number, error, slider}
  let model = null;
  let charts = [];
  let marks = [];
  let bands = null;
  const metricCells = new Map();
  const verdictCards = new Map();

  const actions = h('div', { class: 'bench-actions' },
    h('button', { type: 'button', id: 'bench-reset', onclick: () => model?.reset() }, 'Reset to reference'),
    h('button', { type: 'button', id: 'bench-keep', onclick: () => keep() }, 'Keep this design'),
    h('button', { type: 'button', id: 'bench-optimise', class: 'primary', onclick: () => optimise() }, 'Optimise from here'),
    keepResult);

  // overall verdict and one card per constraint, updated in place
  const overall = h('div', { class: 'verdict overall', id: 'bench-verdict', dataset: { verdict: '' } },
    h('div', { class: 'verdict-label' }, 'Design'), h('div', { class: 'verdict-value' }, '…'),
    h('div', { class: 'verdict-limit' }, 'all constraints'));
  verdicts.append(overall);
  for (const [key, label] of CONSTRAINTS) {
    const card = h('div', { class: 'verdict', dataset: { constraint: key } },
      h('div', { class: 'verdict-label' }, label), h('div', { class: 'verdict-value' }, '–'), h('div', { class: 'verdict-limit' }, ''));
    verdictCards.set(key, card);
    verdicts.append(card);
  }
  for (const [name, label] of METRICS) {
    const value = h('div', { class: 'metric-value', dataset: { metric: name } }, '–');
    const spread = h('div', { class: 'metric-spread muted small', dataset: { metricSpread: name } });
    metricCells.set(name, { value, spread });
    metrics.append(h('div', { class: 'metric' }, h('div', { class: 'metric-label' }, label), value, spread));
  }

  function sliderRow(slider) {
    const range = h('input', { type: 'range', min: slider.min, max: slider.max, step: slider.step, 'data-path': slider.path, 'aria-label': slider.label });
    const number = h('input', { type: 'number', min: slider.min, max: slider.max, step: slider.step, 'data-path-number': slider.path, class: 'bench-number', 'aria-label': `${slider.label} (${slider.unit})` });
    const error = h('div', { class: 'field-error' });
    range.addEventListener('input', () => {
      number.value = range.value;
      model.set(slider.path, toSI(Number(range.value), slider.unit));
    });
    number.addEventListener('input', () => {
      const v = Number(number.value);
      if (number.value === '' || !Number.isFinite(v)) return;
      range.value = String(v);
      model.set(slider.path, toSI(v, slider.unit));
    });
    const row = h('div', { class: 'field bench-field', dataset: { path: slider.path } },
      h('span', { class: 'field-label' }, slider.label),
      h('span', { class: 'field-input' }, range, number, h('span', { class: 'unit' }, slider.unit)), error);
    controls.set(slider.path, { row, range, number, error, slider });
    return row;
  }

  const trigger = h('select', { id: 'bench-trigger', 'data-path': TRIGGER_PATH, onchange: () => model.set(TRIGGER_PATH, trigger.value) },
    TRIGGERS.map(([value, label]) => h('option', { value }, label)));
  sliders.append(
    ...SLIDERS.slice(0, 4).map(sliderRow),
    h('label', { class: 'field bench-field', dataset: { path: TRIGGER_PATH } }, h('span', { class: 'field-label' }, 'RV2 re-opens'),
      h('span', { class: 'field-input' }, trigger), h('div', { class: 'field-error' })),
    ...SLIDERS.slice(4).map(sliderRow));

  const bandToggle = h('input', { type: 'checkbox', id: 'bench-band-on', onchange: () => model.setBand('on', bandToggle.checked) });
  const tolInputs = TOLERANCES.map((t) => {
    const input = h('input', { type: 'number', min: 0, max: 50, step: 0.5, class: 'bench-number', 'data-tolerance': t.key });
    input.addEventListener('input', () => {
      const v = Number(input.value);
      if (input.value !== '' && Number.isFinite(v) && v >= 0) model.setBand(t.key, v);
    });
    return [t, input];
  });
  bandBox.append(
    h('label', { class: 'bench-band-toggle' }, bandToggle, ' Tolerance band (every corner of the box)'),
    ...tolInputs.map(([t, input]) => h('label', { class: 'bench-tolerance' }, t.label, input, '%')));

  const element = h('div', { class: 'bench-page' },
    h('section', { class: 'panel' },
      h('div', { class: 'panel-head' }, h('h2', {}, 'Live bench'),
        h('span', { class: 'muted small' }, 'drag a design and watch the launch (lumped model, nothing stored)'),
        h('span', { class: 'spacer' }), statusLine),
      actions, message),
    h('div', { class: 'columns' },
      h('section', { class: 'panel form-panel', id: 'bench-controls' }, h('h3', {}, 'Design'), sliders, h('h3', {}, 'Tolerances'), bandBox),
      results));

  function fill() {
    const design = model.design();
    const band = model.band();
    const current = getPath(design, TRIGGER_PATH) || 'stop';
    trigger.value = current;
    for (const { row, range, number, slider } of controls.values()) {
      row.hidden = Boolean(slider.trigger) && slider.trigger !== current;
      const si = getPath(design, slider.path);
      if (typeof si !== 'number') continue;
      const v = fromSI(si, slider.unit);
      range.value = String(v);
      number.value = String(v);
    }
    bandToggle.checked = band.on;
    for (const [t, input] of tolInputs) input.value = String(band[t.key]);
  }

  function clearErrors() {
    for (const el of element.querySelectorAll('.bench-field')) {
      el.classList.remove('invalid');
      replace(el.querySelector('.field-error'));
    }
    replace(message);
    message.className = 'message';
  }

  function show(preview) {
    clearErrors();
    results.classList.remove('stale');
    const robust = preview.robust || null;
    const feasible = robust ? robust.feasible : preview.feasible;
    overall.dataset.verdict = feasible ? 'feasible' : 'infeasible';
    overall.className = `verdict overall ${feasible ? 'ok' : 'violated'}`;
    overall.children[1].textContent = feasible ? 'feasible' : 'infeasible';
    overall.children[2].textContent = robust
      ? `worst of ${robust.scenarios.length} scenarios (#${robust.worst_scenario})`
      : 'all constraints';
    const constraints = robust ? robust.constraints : preview.constraints;
    for (const [key, , unit] of CONSTRAINTS) {
      const card = verdictCards.get(key);
      const verdict = constraints[key];
      card.hidden = !verdict;
      if (!verdict) continue;
      card.className = `verdict ${verdict.ok ? 'ok' : 'violated'}`;
      card.dataset.ok = String(verdict.ok);
      card.children[1].textContent = fmt(verdict.value, unit);
      card.children[2].textContent = `limit ${fmt(verdict.limit, unit)} · ${verdict.ok ? 'ok' : 'violated'}${robust ? ' (worst)' : ''}`;
    }
    for (const [name, , unit] of METRICS) {
      const { value, spread } = metricCells.get(name);
      value.textContent = fmt(preview.metrics[name], unit);
      value.dataset.value = String(preview.metrics[name]);
      if (robust) {
        const values = robust.scenarios.map((s) => s.metrics[name]).filter(Number.isFinite);
        spread.textContent = values.length ? `${fmt(Math.min(...values), unit)} … ${fmt(Math.max(...values), unit)}` : '';
      } else {
        spread.textContent = '';
      }
    }
    marks = [...preview.events].sort((a, b) => a.t - b.t).map((ev) => ({ x: ev.t * 1e3, kind: ev.kind, label: ev.kind === 'valve' ? '' : ev.kind }));
    bands = robust ? scenarioBands(preview.series, robust.scenarios) : null;
    draw(preview.series);
  }

  function draw(series) {
    if (!charts.length) {
      const width = Math.max(400, chartBox.clientWidth - 8);
      charts = LAUNCH_CHARTS.map((spec, i) => {
        const data = launchChartData(spec, series);
        const specWithValues = { ...spec, series: spec.series.map((s, k) => ({ ...s, values: data[k + 1] })) };
        return timeChart(h('div', { class: 'chart' }), data[0], specWithValues, {
          events: () => marks, syncKey: 'bench', width, bands: () => (bands ? bands[i] : null),
        });
      });
      chartBox.append(...charts.map((c) => c.root.parentElement));
      window.__benchCharts = charts;
      return;
    }
    charts.forEach((chart, i) => chart.setData(launchChartData(LAUNCH_CHARTS[i], series)));
  }

  function invalid(res) {
    clearErrors();
    results.classList.add('stale');
    message.className = 'message error';
    message.textContent = res.status === 422 ? `${fieldErrorSummary(res)} The results shown are of the last valid design.` : problemText(res);
    for (const err of res.body?.errors || []) {
      const path = String(err.path || '').replace(/^case\./, '');
      const row = element.querySelector(`.bench-field[data-path="${CSS.escape(path)}"]`);
      if (row) {
        row.classList.add('invalid');
        row.querySelector('.field-error').append(h('div', {}, err.message));
      } else {
        message.append(h('div', { class: 'small' }, h('code', {}, err.path || '(document)'), ' ', err.message));
      }
    }
  }

  async function keep() {
    const design = { ...structuredClone(model.design()), name: 'bench-design' };
    replace(keepResult, 'submitting…');
    const res = await api('/api/v1/cases', { method: 'POST', body: design });
    if (!res.ok) {
      replace(keepResult, h('span', { class: 'error' }, problemText(res)));
      return;
    }
    replace(keepResult, `kept as a ${res.body.status} case: `,
      h('a', { id: 'bench-keep-link', href: `#/cases/${encodeURIComponent(res.body.id)}` }, `open case ${res.body.id.slice(0, 8)}`));
  }

  function optimise() {
    const design = structuredClone(model.design());
    const current = getPath(design, TRIGGER_PATH);
    const study = defaultStudy(design);
    study.name = 'bench-design';
    // every slider of this design, over the slider's range, starting from here; the
    // re-open position is left out (its bound would depend on the braking length)
    study.variables = SLIDERS.filter((s) => (!s.trigger || s.trigger === current) && s.trigger !== 'position').map((s) => {
      const lower = toSI(s.min, s.unit);
      const upper = toSI(s.max, s.unit);
      const value = getPath(design, s.path);
      return { path: s.path, lower, upper, initial: Math.min(upper, Math.max(lower, value)) };
    });
    openStudyDraft(study);
  }

  function onResize() {
    const w = Math.max(400, chartBox.clientWidth - 8);
    for (const c of charts) c.setSize({ width: w, height: c.height });
  }
  window.addEventListener('resize', onResize);

  return {
    element,
    bind(m) { model = m; },
    fill,
    show,
    invalid,
    status(text, bad = false) {
      statusLine.textContent = text;
      statusLine.classList.toggle('error', bad);
    },
    destroy() {
      window.removeEventListener('resize', onResize);
      for (const c of charts) c.destroy();
      charts = [];
    },
  };
}
