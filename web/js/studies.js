// The studies page: submit a study (JSON editor prefilled from the reference case and the
// three damper variables of docs/case-format.md), and the list with live progress.

import { api, problemText } from './api.js';
import { fmt, h, replace, unitOfMetric } from './dom.js';
import { jobList, submitJob } from './jobs.js';

/** The study of docs/case-format.md over a given case, with RV2's re-open time as a fourth
 *  variable: RV2 re-opens `control.rv2_reopen.time` after the reed switch (the `delay`
 *  trigger), which vents the cushion before the piston stops instead of after it. The
 *  methods' defaults search globally (a space-filling start and restarts), so no method
 *  options are needed (docs/optimisation.md). */
export function defaultStudy(example) {
  const limits = example.limits || {};
  const reopen = example.control?.rv2_reopen?.trigger === 'delay' ? example.control.rv2_reopen.time : 0.015;
  return {
    name: 'reference-damper',
    case: { ...example, control: { ...example.control, rv2_reopen: { trigger: 'delay', time: reopen } } },
    variables: [
      { path: 'control.braking_length', lower: 0.3, upper: 4.0 },
      { path: 'valves.rv1.diameter', lower: 0.01, upper: 0.08 },
      { path: 'valves.rv2.diameter', lower: 0.02, upper: 0.10 },
      { path: 'control.rv2_reopen.time', lower: 0.005, upper: 0.08 },
    ],
    objective: { metric: 'uav_exit_speed', sense: 'maximize' },
    constraints: [
      { metric: 'impact_speed', max: limits.impact_speed ?? 1.1 },
      { metric: 'bounce_back', max: limits.bounce_back ?? 0.005 },
    ],
    method: 'nelder-mead',
    max_evaluations: 300,
  };
}

/** A robustness block around a case: RV2's delay ±10% and the receiver pressure ±2%,
 *  every corner and the nominal point (5 scenarios per design). */
export function robustBlock(doc) {
  const delay = doc?.valves?.rv2?.delay ?? 0.015;
  const pressure = doc?.receiver?.pressure ?? 1.0e6;
  const round = (x) => Number(x.toPrecision(6));
  return {
    parameters: [
      { path: 'valves.rv2.delay', lower: round(delay * 0.9), upper: round(delay * 1.1) },
      { path: 'receiver.pressure', lower: round(pressure * 0.98), upper: round(pressure * 1.02) },
    ],
    scenarios: 'corners',
    objective: 'nominal',
  };
}

const DRAFT_KEY = 'catapult.studyDraft';

/** Open the study form pre-filled with `study` (the bench's "Optimise from here"). */
export function openStudyDraft(study) {
  sessionStorage.setItem(DRAFT_KEY, JSON.stringify(study));
  location.hash = '#/studies';
}

/** The study handed over by `openStudyDraft`, once. */
function takeStudyDraft() {
  const text = sessionStorage.getItem(DRAFT_KEY);
  sessionStorage.removeItem(DRAFT_KEY);
  return text;
}

export function renderStudies(root, _param, ctx) {
  replace(root, h('div', { class: 'columns' },
    h('section', { class: 'panel form-panel' }, studyForm()),
    h('section', { class: 'panel grow' }, studyList(ctx))));
}

function studyForm() {
  const editor = h('textarea', { id: 'study-json', class: 'json', spellcheck: 'false', rows: 26 });
  const errors = h('ul', { class: 'field-errors', id: 'study-errors' });
  const message = h('p', { class: 'message', id: 'study-message' });
  const submit = h('button', { type: 'submit', class: 'primary', id: 'submit-study' }, 'Submit study');

  function edit(change) {
    try {
      const doc = JSON.parse(editor.value);
      change(doc);
      editor.value = JSON.stringify(doc, null, 2);
    } catch (err) {
      replace(errors, h('li', {}, `JSON: ${err.message}`));
    }
  }
  const preset = (label, change) => h('button', { type: 'button', class: 'chip', onclick: () => edit(change) }, label);

  async function load() {
    const draft = takeStudyDraft();
    if (draft) {
      editor.value = JSON.stringify(JSON.parse(draft), null, 2);
      return;
    }
    const res = await api('/api/v1/example');
    if (!res.ok) {
      message.className = 'message error';
      message.textContent = `Could not load the reference case: ${problemText(res)}`;
      return;
    }
    editor.value = JSON.stringify(defaultStudy(res.body), null, 2);
  }

  async function onSubmit(ev) {
    ev.preventDefault();
    replace(errors);
    message.className = 'message';
    message.textContent = '';
    let body;
    try {
      body = JSON.parse(editor.value);
    } catch (err) {
      replace(errors, h('li', {}, `JSON: ${err.message}`));
      return;
    }
    const showErrors = (list) => {
      for (const err of list) errors.append(h('li', {}, h('code', {}, err.path || '(document)'), ' ', err.message));
    };
    await submitJob({ collection: '/api/v1/studies', kind: 'study', body, button: submit, message, showErrors });
  }

  load();
  return h('form', { id: 'new-study', onsubmit: onSubmit, novalidate: true },
    h('div', { class: 'panel-head' }, h('h2', {}, 'New study'), h('span', { class: 'spacer' }),
      h('button', { type: 'button', class: 'link', onclick: load }, 'reset')),
    h('div', { class: 'chips' }, h('span', { class: 'muted small' }, 'method:'),
      preset('Nelder–Mead', (d) => { d.method = 'nelder-mead'; delete d.samples; }),
      preset('Gradient', (d) => { d.method = 'gradient'; delete d.samples; }),
      preset('Sweep × 20', (d) => { d.method = 'sweep'; d.samples = 20; d.max_evaluations = Math.max(20, d.max_evaluations || 0); }),
      preset('Robust ±10% RV2 delay, ±2% receiver', (d) => { d.robustness = robustBlock(d.case); }),
      preset('Nominal', (d) => { delete d.robustness; })),
    editor, errors, message, h('div', { class: 'actions' }, submit));
}

/** The best objective with its unit (the summary carries the objective's metric). */
function bestObjective(item) {
  const best = item.best?.objective;
  if (best == null) return '–';
  return fmt(best, item.objective_metric ? unitOfMetric(item.objective_metric) : 'none');
}

function studyList(ctx) {
  const count = (item, done) => `${done ?? item.evaluations ?? 0} / ${item.max_evaluations ?? '–'}`;
  return jobList(ctx, {
    kind: 'study',
    collection: '/api/v1/studies',
    title: 'Studies',
    id: 'study-list',
    empty: 'No studies yet.',
    columns: [
      { head: 'Method', cell: (item) => item.method || '–' },
      {
        head: 'Evaluations',
        cell: (item) => h('span', { dataset: { max: item.max_evaluations ?? '–' } }, count(item)),
        update: (td, ev) => {
          if (ev.evaluations != null) td.firstChild.textContent = `${ev.evaluations} / ${td.firstChild.dataset.max}`;
        },
      },
      { head: 'Best objective', cell: bestObjective },
    ],
  });
}
