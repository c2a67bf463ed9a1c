// The case page: constraint verdicts, key metrics, synchronised charts against time with
// the events marked, the readout at the cursor, and for axisymmetric runs the (r, z)
// field at the cursor's time with play and scrub.

import { api, problemText } from './api.js';
import { launchChartSpecs, timeChart } from './charts.js';
import { badge, fmt, h, num, progressBar, replace, setProgress, when } from './dom.js';
import { fieldView, nearestFrame, QUANTITIES } from './field.js';

const FINISHED = ['succeeded', 'failed', 'cancelled'];

/** The readout at the cursor: series column, label, display unit. */
const READOUT = [
  ['t', 'Time', 'ms'], ['x', 'Piston position', 'mm'], ['v', 'Piston speed', 'mps'],
  ['a_cart_g', 'Cart overload', 'g'], ['p_drive', 'Drive pressure', 'bar'],
  ['p_cushion', 'Cushion pressure', 'bar'], ['p_receiver', 'Receiver pressure', 'bar'],
  ['f_supply', 'Supply valve open', 'none'], ['f_rv1', 'RV1 open', 'none'], ['f_rv2', 'RV2 open', 'none'],
  ['T_drive', 'Drive temperature', 'K'], ['T_cushion', 'Cushion temperature', 'K'],
];

export function renderCase(root, id, ctx) {
  const head = h('section', { class: 'panel' });
  const body = h('div', { id: 'case-body' });
  replace(root, head, body);
  let shownStatus = null;

  async function load() {
    const res = await api(`/api/v1/cases/${encodeURIComponent(id)}`);
    if (!res.ok) {
      replace(head, h('p', { class: 'error' }, problemText(res)));
      return;
    }
    const item = res.body;
    if (item.status === shownStatus && !FINISHED.includes(item.status)) {
      updateProgress(item);
      return;
    }
    shownStatus = item.status;
    renderHead(head, item, load);
    if (item.status === 'succeeded') renderResult(body, item, ctx);
    else if (item.status === 'failed') replace(body, h('section', { class: 'panel error-box', id: 'case-error' }, h('h3', {}, 'The run failed'), h('p', {}, item.error || 'no reason given')));
    else if (item.status === 'cancelled') replace(body, h('section', { class: 'panel muted' }, 'The case was cancelled.'));
    else replace(body, h('section', { class: 'panel muted' }, 'Waiting for the solver…'));
  }

  function updateProgress(item) {
    const bar = head.querySelector('.progress');
    if (bar) setProgress(bar, item.progress);
  }

  ctx.on('case', (ev) => {
    if (ev.id !== id) return;
    if (ev.status === shownStatus && !FINISHED.includes(ev.status)) updateProgress(ev);
    else load();
  });
  ctx.every(2000, () => { if (!FINISHED.includes(shownStatus)) load(); });
  load();
}

function renderHead(head, item, reload) {
  const actions = [];
  if (!FINISHED.includes(item.status)) {
    actions.push(h('button', {
      class: 'danger', onclick: async () => {
        const res = await api(`/api/v1/cases/${encodeURIComponent(item.id)}/cancel`, { method: 'POST' });
        if (!res.ok) alert(problemText(res));
        reload();
      },
    }, 'Cancel'));
  }
  if (item.status === 'succeeded') {
    actions.push(h('a', { class: 'button', id: 'csv-link', href: `/api/v1/cases/${encodeURIComponent(item.id)}/series?format=csv`, download: `${item.name || 'case'}-series.csv` }, 'Series CSV'));
  }
  replace(head,
    h('div', { class: 'panel-head' },
      h('a', { href: '#/cases', class: 'back' }, '← cases'),
      h('h2', { id: 'case-title' }, item.name || 'case'), badge(item.status),
      h('span', { class: 'muted mono' }, item.fidelity || ''),
      h('span', { class: 'spacer' }), actions),
    FINISHED.includes(item.status) ? null : progressBar(item.progress),
    h('div', { class: 'muted small' }, `id ${item.id} · hash ${String(item.case_hash || '').slice(0, 12)} · created ${when(item.created_at)} · finished ${when(item.finished_at)}`));
}

/** Most field frames the page loads: every frame of the paper's grid is ~0.3 MB of JSON. */
const MAX_FRAMES = 40;

/** The frame stride that keeps an axisymmetric run's page under MAX_FRAMES frames. */
function frameStride(item) {
  const requested = Number(item.case?.solver?.frames ?? 200);
  return Math.max(1, Math.ceil(requested / MAX_FRAMES));
}

async function renderResult(body, item, ctx) {
  replace(body, h('p', { class: 'muted' }, 'Loading the series…'));
  const result = item.result;
  const fidelity = item.fidelity || result?.fidelity;
  const [seriesRes, framesRes] = await Promise.all([
    api(`/api/v1/cases/${encodeURIComponent(item.id)}/series`),
    fidelity === 'axisymmetric' ? api(`/api/v1/cases/${encodeURIComponent(item.id)}/frames?every=${frameStride(item)}`) : null,
  ]);
  if (!seriesRes.ok) {
    replace(body, h('p', { class: 'error' }, `Series: ${problemText(seriesRes)}`));
    return;
  }
  const frames = framesRes?.ok && framesRes.body?.frames?.length ? framesRes.body : null;
  replace(body, result ? verdicts(result) : null, result ? metricsPanel(result) : null);
  bench(body, seriesRes.body, result?.events || [], frames, ctx);
  if (result) body.append(eventTable(result.events));
}

function verdicts(result) {
  const c = result.constraints || {};
  const card = (label, verdict, unit) => (verdict
    ? h('div', { class: `verdict ${verdict.ok ? 'ok' : 'violated'}`, dataset: { ok: String(verdict.ok) } },
      h('div', { class: 'verdict-label' }, label),
      h('div', { class: 'verdict-value' }, fmt(verdict.value, unit)),
      h('div', { class: 'verdict-limit' }, `limit ${fmt(verdict.limit, unit)} · ${verdict.ok ? 'ok' : 'violated'}`))
    : null);
  return h('section', { class: 'verdicts', id: 'verdicts' },
    h('div', { class: `verdict overall ${result.feasible ? 'ok' : 'violated'}` },
      h('div', { class: 'verdict-label' }, 'Design'),
      h('div', { class: 'verdict-value' }, result.feasible ? 'feasible' : 'infeasible'),
      h('div', { class: 'verdict-limit' }, 'all constraints')),
    card('Impact speed', c.impact_speed, 'mps'),
    card('Bounce back', c.bounce_back, 'mm'),
    card('Max pressure', c.max_pressure, 'bar'));
}

function metricsPanel(result) {
  const m = result.metrics || {};
  const items = [
    ['UAV exit speed', fmt(m.uav_exit_speed, 'mps')], ['Release', fmt(m.release_time, 'ms')],
    ['Reed switch', fmt(m.switch_time, 'ms')], ['Peak rod speed', fmt(m.peak_rod_speed, 'mps')],
    ['Peak overload (launch)', fmt(m.peak_overload_launch_g, 'g')],
    ['Peak overload (after release)', fmt(m.peak_overload_after_release_g, 'g')],
    ['Peak cushion pressure', fmt(m.peak_cushion_pressure, 'bar')],
    ['Min drive pressure after switch', fmt(m.min_drive_pressure_after_switch, 'bar')],
    ['Final position', fmt(m.final_position, 'mm')], ['Air used', fmt(m.air_used, 'kg')],
    ['Energy balance error', num(m.energy_balance_error, 2)],
    ['Steps · wall time', `${result.stats?.steps ?? '–'} · ${fmt(result.stats?.wall_time_s, 's', 3)}`],
  ];
  return h('section', { class: 'panel metrics', id: 'metrics' },
    items.map(([k, v]) => h('div', { class: 'metric' }, h('div', { class: 'metric-label' }, k), h('div', { class: 'metric-value' }, v))));
}

/** The bench: charts, readout, and the field view when the run has frames. */
function bench(body, series, events, frames, ctx) {
  const time = series.t.map((t) => t * 1e3);
  const marks = [...events].sort((a, b) => a.t - b.t).map((ev) => ({ x: ev.t * 1e3, kind: ev.kind, label: ev.kind === 'valve' ? '' : ev.kind }));
  const chartBox = h('div', { class: 'charts', id: 'charts' });
  const readout = readoutPanel();
  const field = frames ? fieldPanel(frames) : null;
  if (field) body.append(field.element);
  body.append(h('section', { class: 'bench' },
    h('div', { class: 'bench-main' }, h('div', { class: 'panel' }, chartBox)),
    h('aside', { class: 'bench-side' }, readout.element)));

  let steering = false; // set while the scrubber moves the cursor, so the field keeps its frame
  const onCursor = (u) => {
    const idx = u.cursor.idx;
    if (idx == null) return;
    readout.show(series, idx);
    if (field && !steering) field.follow(series.t[idx]);
  };
  const width = Math.max(400, chartBox.clientWidth - 8);
  const specs = launchChartSpecs(series);
  let charts = [];
  const onZoom = (source) => { // one time axis: a zoom on one chart zooms them all
    const { min, max } = source.scales.x;
    for (const c of charts) {
      if (c !== source && (c.scales.x.min !== min || c.scales.x.max !== max)) c.setScale('x', { min, max });
    }
  };
  charts = specs.map((spec) => timeChart(h('div', { class: 'chart' }), time, spec, { events: marks, syncKey: 'case', width, onCursor, onZoom }));
  chartBox.append(...charts.map((c) => c.root.parentElement));
  readout.show(series, 0);
  window.__catapultCharts = charts;

  if (field) {
    field.onScrub((t) => {
      const u = charts[0];
      steering = true;
      u.setCursor({ left: u.valToPos(t * 1e3, 'x'), top: u.bbox.height / devicePixelRatio / 2 });
      steering = false;
    });
    ctx.onLeave(field.stop);
  }
  const onResize = () => {
    const w = Math.max(400, chartBox.clientWidth - 8);
    for (const c of charts) c.setSize({ width: w, height: c.height });
  };
  window.addEventListener('resize', onResize);
  ctx.onLeave(() => window.removeEventListener('resize', onResize));
  ctx.onLeave(() => { for (const c of charts) c.destroy(); });
}

function readoutPanel() {
  const cells = new Map();
  const rows = READOUT.map(([key, label]) => {
    const value = h('span', { class: 'readout-value', dataset: { key } }, '–');
    cells.set(key, value);
    return h('div', { class: 'readout-row' }, h('span', { class: 'readout-label' }, label), value);
  });
  return {
    element: h('div', { class: 'panel readout', id: 'readout' }, h('h3', {}, 'At the cursor'), rows,
      h('p', { class: 'muted small' }, 'Move over a chart; drag to zoom, double-click to reset.')),
    show(series, idx) {
      for (const [key, , unit] of READOUT) {
        const col = series[key];
        cells.get(key).textContent = col ? fmt(col[idx], unit, 4) : '–';
      }
    },
  };
}

function fieldPanel(frames) {
  const view = fieldView(frames);
  const scrubber = h('input', { type: 'range', min: 0, max: frames.frames.length - 1, value: 0, step: 1, id: 'field-scrubber', class: 'grow' });
  const play = h('button', { id: 'field-play', class: 'primary' }, 'Play');
  const select = h('select', { id: 'field-quantity' }, Object.entries(QUANTITIES).map(([k, q]) => h('option', { value: k }, `${q.label} (${q.unit})`)));
  let timer = null;
  let scrubListener = () => {};

  const goTo = (i) => {
    view.show(i);
    scrubber.value = String(view.current);
    scrubListener(frames.frames[view.current].t);
  };
  const stop = () => {
    clearInterval(timer);
    timer = null;
    play.textContent = 'Play';
  };
  play.addEventListener('click', () => {
    if (timer) return stop();
    if (view.current >= frames.frames.length - 1) goTo(0);
    play.textContent = 'Pause';
    timer = setInterval(() => {
      if (view.current >= frames.frames.length - 1) return stop();
      goTo(view.current + 1);
    }, 60);
    return undefined;
  });
  scrubber.addEventListener('input', () => goTo(Number(scrubber.value)));
  select.addEventListener('change', () => view.setQuantity(select.value));
  view.show(0);
  return {
    element: h('section', { class: 'panel field-panel', id: 'field' },
      h('div', { class: 'panel-head' }, h('h3', {}, 'Field in the cylinder (r, z)'), h('span', { class: 'spacer' }), select),
      view.element,
      h('div', { class: 'player' }, play, scrubber)),
    follow(t) {
      view.show(nearestFrame(frames, t));
      scrubber.value = String(view.current);
    },
    onScrub(fn) { scrubListener = fn; },
    stop,
  };
}

function eventTable(events) {
  return h('section', { class: 'panel' }, h('h3', {}, 'Events'),
    h('table', { class: 'table compact', id: 'events' },
      h('thead', {}, h('tr', {}, ['Time', 'Event', 'Detail', 'Piston position', 'Piston speed'].map((c) => h('th', {}, c)))),
      h('tbody', {}, events.map((ev) => h('tr', {},
        h('td', {}, fmt(ev.t, 'ms', 5)), h('td', {}, h('span', { class: `event-kind ev-${ev.kind}` }, ev.kind)),
        h('td', {}, ev.detail || ''), h('td', {}, fmt(ev.x, 'mm')), h('td', {}, fmt(ev.v, 'mps')))))));
}
