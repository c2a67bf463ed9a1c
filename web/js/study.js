// The study page: live progress, every evaluation (variables, objective, violation,
// feasibility), the best feasible design with a link to its case, and each variable
// against the objective with feasible and infeasible designs told apart. A robust study
// (with a `robustness` block) also shows, per evaluation, the spread of each constraint
// metric over the scenarios (best to worst, as a band with the nominal value), and the
// best design's worst case of each constraint with the scenario where it binds.
/* global uPlot */

import { api, problemText } from './api.js';
import { scatterChart } from './charts.js';
import { badge, fmt, h, num, progressBar, replace, setPath, setProgress, unitOfMetric, unitOfPath, UNITS, when } from './dom.js';

const FINISHED = ['succeeded', 'failed', 'cancelled'];

export function renderStudy(root, id, ctx) {
  const state = { id, study: null, summary: null, evaluations: [], charts: [], spreads: [], shownStatus: null };
  const head = h('section', { class: 'panel' });
  const best = h('section', { class: 'panel', id: 'best' });
  const chartsBox = h('section', { class: 'panel scatter-grid', id: 'scatters' });
  const tableBody = h('tbody');
  const table = h('section', { class: 'panel' }, h('h3', {}, 'Evaluations'),
    h('div', { class: 'table-scroll' }, h('table', { class: 'table compact', id: 'evaluations' }, h('thead'), tableBody)));
  replace(root, head, best, chartsBox, table);

  async function loadSummary() {
    const res = await api(`/api/v1/studies/${encodeURIComponent(id)}`);
    if (!res.ok) {
      replace(head, h('p', { class: 'error' }, problemText(res)));
      return;
    }
    const first = !state.study;
    state.summary = res.body;
    state.study = res.body.study;
    if (first) setupCharts(state, chartsBox, table);
    renderHead(head, state);
    renderBest(best, state);
    if (state.shownStatus !== res.body.status && FINISHED.includes(res.body.status)) await loadEvaluations();
    state.shownStatus = res.body.status;
  }

  let fetching = false;
  async function loadEvaluations() {
    if (fetching || !state.study) return;
    fetching = true;
    const last = state.evaluations.length ? state.evaluations[state.evaluations.length - 1].index : null;
    const res = await api(`/api/v1/studies/${encodeURIComponent(id)}/evaluations${last == null ? '' : `?after=${last}`}`);
    fetching = false;
    if (!res.ok) return;
    const fresh = res.body.items.filter((e) => last == null || e.index > last);
    if (!fresh.length) return;
    state.evaluations.push(...fresh);
    for (const ev of fresh) tableBody.prepend(evaluationRow(state.study, ev));
    updateCharts(state);
  }

  let pending = null;
  const soon = (fn) => { if (!pending) pending = setTimeout(() => { pending = null; fn(); }, 250); };
  ctx.on('evaluation', (ev) => { if (ev.study_id === id) soon(loadEvaluations); });
  ctx.on('study', (ev) => {
    if (ev.id !== id) return;
    if (FINISHED.includes(ev.status)) loadSummary();
    else {
      const bar = head.querySelector('.progress');
      if (bar) setProgress(bar, ev.progress);
      const count = head.querySelector('#study-count');
      if (count && ev.evaluations != null) count.textContent = `${ev.evaluations} / ${state.summary?.max_evaluations ?? '–'} evaluations`;
    }
  });
  ctx.every(2000, () => {
    if (FINISHED.includes(state.shownStatus)) return;
    loadSummary();
    loadEvaluations();
  });
  ctx.onLeave(() => { for (const c of state.charts) c.chart.destroy(); });
  loadSummary().then(loadEvaluations);
}

function renderHead(head, state) {
  const s = state.summary;
  const actions = FINISHED.includes(s.status) ? null : h('button', {
    class: 'danger', onclick: async () => {
      const res = await api(`/api/v1/studies/${encodeURIComponent(s.id)}/cancel`, { method: 'POST' });
      if (!res.ok) alert(problemText(res));
    },
  }, 'Cancel');
  const objective = state.study.objective;
  replace(head,
    h('div', { class: 'panel-head' }, h('a', { href: '#/studies', class: 'back' }, '← studies'),
      h('h2', { id: 'study-title' }, s.name || 'study'), badge(s.status), h('span', { class: 'muted mono' }, s.method),
      h('span', { class: 'spacer' }), h('span', { id: 'study-count' }, `${s.evaluations ?? 0} / ${s.max_evaluations ?? '–'} evaluations`), actions),
    FINISHED.includes(s.status) ? null : progressBar(s.progress),
    h('div', { class: 'muted small' },
      `${objective.sense} ${objective.metric} · subject to ${constraintText(state.study)} · created ${when(s.created_at)}`),
    s.error ? h('p', { class: 'error' }, s.error) : null,
    s.result?.message ? h('p', { class: 'muted' }, s.result.message) : null);
}

function constraintText(study) {
  const list = study.constraints || [];
  if (!list.length) return 'the case limits';
  return list.map((c) => {
    const unit = unitOfMetric(c.metric);
    return [c.min != null ? `${c.metric} ≥ ${fmt(c.min, unit)}` : null, c.max != null ? `${c.metric} ≤ ${fmt(c.max, unit)}` : null].filter(Boolean).join(', ');
  }).join('; ');
}

function renderBest(box, state) {
  const s = state.summary;
  const study = state.study;
  const best = s.result?.best?.evaluation || s.best;
  const closest = best ? null : s.result?.closest;
  if (!best && !closest) {
    replace(box, h('h3', {}, 'Best feasible design'),
      h('p', { class: 'muted', id: 'best-none' }, FINISHED.includes(s.status) ? 'No design was evaluated.' : 'None feasible yet.'));
    return;
  }
  const design = best || closest;
  const unit = unitOfMetric(study.objective.metric);
  const open = h('button', { class: 'primary', id: best ? 'open-best' : 'open-closest' }, 'Open its case');
  open.addEventListener('click', async () => {
    open.disabled = true;
    const res = await api('/api/v1/cases', { method: 'POST', body: (best && s.result?.best?.case) || caseOf(study, design) });
    open.disabled = false;
    if (res.ok) location.hash = `#/cases/${res.body.id}`;
    else alert(problemText(res));
  });
  const title = best
    ? `Best feasible design · evaluation ${design.index}`
    : `No feasible design · the closest is evaluation ${design.index} (violation ${num(design.violation, 3)})`;
  replace(box, h('div', { class: 'panel-head' }, h('h3', {}, title), h('span', { class: 'spacer' }), open),
    h('div', { class: 'metrics' },
      h('div', { class: 'metric' }, h('div', { class: 'metric-label' }, study.objective.metric), h('div', { class: 'metric-value', id: 'best-objective' }, fmt(design.objective, unit))),
      study.variables.map((v, i) => h('div', { class: 'metric' }, h('div', { class: 'metric-label' }, v.path), h('div', { class: 'metric-value' }, fmt(design.variables[i], unitOfPath(v.path)))))),
    worstCaseTable(study, best ? s.result?.best?.worst_case : null));
}

/** The best robust design's worst case of each constraint and where it binds. */
function worstCaseTable(study, margins) {
  if (!study.robustness || !margins?.length) return null;
  const params = study.robustness.parameters;
  return h('div', { class: 'table-scroll' }, h('table', { class: 'table compact', id: 'worst-case' },
    h('thead', {}, h('tr', {}, ['constraint', 'limit', 'worst', 'margin', 'binding scenario'].map((c) => h('th', {}, c)))),
    h('tbody', {}, margins.map((m) => {
      const unit = unitOfMetric(m.metric);
      const limit = [m.max != null ? `≤ ${fmt(m.max, unit)}` : null, m.min != null ? `≥ ${fmt(m.min, unit)}` : null].filter(Boolean).join(', ');
      const where = m.scenario === 0 ? 'nominal' : params.map((p, i) => `${p.path} = ${fmt(m.values[i], unitOfPath(p.path))}`).join(', ');
      return h('tr', { class: m.margin >= 0 ? 'feasible' : 'infeasible' },
        h('td', {}, m.metric), h('td', {}, limit), h('td', {}, m.worst == null ? 'failed' : fmt(m.worst, unit)),
        h('td', {}, `${num(m.margin * 100, 2)} %`), h('td', {}, `#${m.scenario} · ${where}`));
    }))));
}

/** The constraint metrics of a study (its own constraints, or the case limits'). */
function constraintMetrics(study) {
  if (study.constraints?.length) return [...new Set(study.constraints.map((c) => c.metric))];
  const list = ['impact_speed', 'bounce_back'];
  if (study.case?.limits?.max_pressure != null) list.push('peak_cushion_pressure');
  return list;
}

/** A band chart of one metric over a robust study's evaluations: the best and worst
 *  scenario (the band) and the nominal value (the line), by evaluation. */
function spreadChart(container, { title, yLabel, width, limit }) {
  const opts = {
    title, width, height: 200,
    scales: { x: { time: false }, y: { auto: true } },
    legend: { show: true, live: false },
    series: [
      { label: 'evaluation' },
      { label: 'worst', stroke: '#dc2626', width: 1, points: { show: true, size: 4 } },
      { label: 'best', stroke: '#059669', width: 1, points: { show: true, size: 4 } },
      { label: 'nominal', stroke: '#2563eb', width: 1.5, points: { show: false } },
      { label: 'limit', stroke: '#0f172a', dash: [6, 4], width: 1, points: { show: false } },
    ],
    bands: [{ series: [1, 2], fill: 'rgba(220, 38, 38, 0.12)' }],
    axes: [{ label: 'evaluation', labelSize: 20, size: 36 }, { label: yLabel, labelSize: 20, size: 56 }],
  };
  const chart = new uPlot(opts, [[], [], [], [], []], container);
  return {
    chart,
    setRows(rows) {
      // What is drawn, for the browser test to compare with the API's spreads.
      container.spreadRows = rows;
      chart.setData([rows.map((r) => r.x), rows.map((r) => r.max), rows.map((r) => r.min), rows.map((r) => r.nominal), rows.map(() => limit ?? null)]);
    },
  };
}

/** The study's case with a design's variables applied. */
function caseOf(study, evaluation) {
  const doc = structuredClone(study.case);
  study.variables.forEach((v, i) => setPath(doc, v.path, evaluation.variables[i]));
  doc.name = `${study.name || 'study'} #${evaluation.index}`;
  return doc;
}

function setupCharts(state, box, table) {
  const study = state.study;
  const objUnit = unitOfMetric(study.objective.metric);
  const yLabel = `${study.objective.metric}${UNITS[objUnit].label ? ` (${UNITS[objUnit].label})` : ''}`;
  const width = Math.max(320, Math.floor((box.clientWidth - 48) / 2));
  const make = (title, xLabel) => {
    const holder = h('div', { class: 'scatter' });
    box.append(holder);
    return scatterChart(holder, { title, xLabel, yLabel, width });
  };
  state.charts = [
    { ...make('Objective by evaluation', 'evaluation'), x: (e) => e.index },
    ...study.variables.map((v, i) => {
      const unit = unitOfPath(v.path);
      const label = `${v.path}${UNITS[unit].label ? ` (${UNITS[unit].label})` : ''}`;
      return { ...make(`${v.path} against objective`, label), x: (e) => e.variables[i] * UNITS[unit].scale };
    }),
  ];
  const spreadMetrics = study.robustness ? constraintMetrics(study) : [];
  state.spreads = spreadMetrics.map((metric) => {
    const unit = unitOfMetric(metric);
    const holder = h('div', { class: 'scatter spread', dataset: { metric } });
    box.append(holder);
    const limit = (study.constraints || []).find((c) => c.metric === metric)?.max ?? study.case?.limits?.[metric];
    const chart = spreadChart(holder, {
      title: `${metric} over the ${study.robustness.parameters.length}-parameter scenarios`,
      yLabel: `${metric}${UNITS[unit].label ? ` (${UNITS[unit].label})` : ''}`, width,
      limit: limit == null ? null : limit * UNITS[unit].scale,
    });
    return { metric, unit, ...chart };
  });
  state.charts.push(...state.spreads);
  table.querySelector('thead').append(h('tr', {}, ['#', ...study.variables.map((v) => `${v.path} (${UNITS[unitOfPath(v.path)].label || '–'})`),
    `${study.objective.metric} (${UNITS[objUnit].label || '–'})`,
    ...spreadMetrics.map((m) => `${m} best – worst (${UNITS[unitOfMetric(m)].label || '–'})`),
    'violation', 'feasible'].map((c) => h('th', {}, c))));
}

function updateCharts(state) {
  const scale = UNITS[unitOfMetric(state.study.objective.metric)].scale;
  for (const c of state.charts) {
    if (c.setPoints) c.setPoints(state.evaluations.filter((e) => e.objective != null).map((e) => ({ x: c.x(e), y: e.objective * scale, feasible: e.feasible })));
  }
  for (const c of state.spreads || []) {
    const s = UNITS[c.unit].scale;
    const rows = state.evaluations.filter((e) => e.spread?.[c.metric]).sort((a, b) => a.index - b.index).map((e) => {
      const r = e.spread[c.metric];
      const nominal = e.metrics?.[c.metric];
      return { x: e.index, min: r.min * s, max: r.max * s, nominal: nominal == null ? null : nominal * s };
    });
    c.setRows(rows);
  }
}

function evaluationRow(study, ev) {
  const objUnit = unitOfMetric(study.objective.metric);
  const spreadMetrics = study.robustness ? constraintMetrics(study) : [];
  return h('tr', { class: ev.feasible ? 'feasible' : 'infeasible', dataset: { index: ev.index } },
    h('td', {}, ev.index),
    study.variables.map((v, i) => h('td', {}, num(ev.variables[i] * UNITS[unitOfPath(v.path)].scale, 4))),
    h('td', {}, ev.objective == null ? (ev.error || 'failed') : num(ev.objective * UNITS[objUnit].scale, 4)),
    spreadMetrics.map((m) => {
      const r = ev.spread?.[m];
      const s = UNITS[unitOfMetric(m)].scale;
      return h('td', { class: 'spread-cell', dataset: { metric: m } }, r ? `${num(r.min * s, 3)} – ${num(r.max * s, 3)}` : '–');
    }),
    h('td', {}, Number.isFinite(ev.violation) ? num(ev.violation, 3) : '∞'),
    h('td', {}, ev.feasible ? h('span', { class: 'ok' }, '● yes') : h('span', { class: 'bad' }, '○ no')));
}
