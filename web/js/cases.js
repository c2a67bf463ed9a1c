// The cases page: the list with live status, and the new-case form (common fields plus a
// JSON editor for the whole document), with the service's field errors next to fields.

import { api, fieldErrorSummary, problemText } from './api.js';
import { badge, fmt, getPath, h, num, progressBar, replace, setPath, setProgress, UNITS, when } from './dom.js';

/** The common fields of the form: case path, label, display unit, input kind. */
const FORM_FIELDS = [
  { path: 'name', label: 'Name', kind: 'text' },
  { path: 'control.braking_length', label: 'Braking length', unit: 'mm' },
  { path: 'valves.rv1.diameter', label: 'RV1 diameter', unit: 'mm' },
  { path: 'valves.rv2.diameter', label: 'RV2 diameter', unit: 'mm' },
  { path: 'valves.supply.diameter', label: 'Supply valve diameter', unit: 'mm' },
  { path: 'receiver.pressure', label: 'Receiver pressure (abs.)', unit: 'bar' },
  { path: 'mechanics.uav_mass', label: 'UAV mass', unit: 'kg' },
  { path: 'solver.fidelity', label: 'Fidelity', kind: 'select', options: ['lumped', 'axisymmetric'] },
  { path: 'solver.t_end', label: 'Simulated time', unit: 's' },
];

export function renderCases(root, _param, ctx) {
  const list = caseList(ctx);
  const form = newCaseForm();
  replace(root, h('div', { class: 'columns' }, h('section', { class: 'panel form-panel' }, form), h('section', { class: 'panel grow' }, list)));
}

// --- list -----------------------------------------------------------------------------

function caseList(ctx) {
  const body = h('tbody');
  const total = h('span', { class: 'muted' });
  const filter = h('select', { id: 'case-filter', onchange: () => load() },
    ['', 'queued', 'running', 'succeeded', 'failed', 'cancelled'].map((s) => h('option', { value: s }, s || 'all')));
  const rows = new Map();

  async function load() {
    const query = filter.value ? `&status=${filter.value}` : '';
    const res = await api(`/api/v1/cases?limit=50${query}`);
    if (!res.ok) {
      replace(body, h('tr', {}, h('td', { colspan: 7, class: 'error' }, problemText(res))));
      return;
    }
    rows.clear();
    replace(body, res.body.items.map((item) => {
      const row = caseRow(item);
      rows.set(item.id, row);
      return row.tr;
    }));
    if (!res.body.items.length) body.append(h('tr', {}, h('td', { colspan: 7, class: 'muted' }, 'No cases yet: submit one.')));
    total.textContent = `${res.body.total} in all`;
  }

  let reloadTimer = null;
  ctx.on('case', (ev) => {
    const row = rows.get(ev.id);
    if (row && !['succeeded', 'failed', 'cancelled'].includes(ev.status)) row.update(ev);
    else if (!reloadTimer) reloadTimer = setTimeout(() => { reloadTimer = null; load(); }, 300);
  });
  ctx.every(10000, load);
  load();
  return h('div', {},
    h('div', { class: 'panel-head' }, h('h2', {}, 'Cases'), h('span', { class: 'spacer' }), total, filter),
    h('table', { class: 'table', id: 'case-list' },
      h('thead', {}, h('tr', {}, ['Name', 'Status', 'Progress', 'Fidelity', 'Exit speed', 'Feasible', 'Created'].map((c) => h('th', {}, c)))),
      body));
}

function caseRow(item) {
  const status = h('td', {}, badge(item.status));
  const bar = progressBar(item.status === 'succeeded' ? 1 : item.progress);
  const exit = item.metrics ? fmt(item.metrics.uav_exit_speed, 'mps') : '–';
  const feasible = item.feasible == null ? '–' : item.feasible ? h('span', { class: 'ok' }, 'yes') : h('span', { class: 'bad' }, 'no');
  const tr = h('tr', { class: 'clickable', dataset: { id: item.id }, onclick: () => { location.hash = `#/cases/${item.id}`; } },
    h('td', {}, h('a', { href: `#/cases/${encodeURIComponent(item.id)}` }, item.name || item.id.slice(0, 8))),
    status, h('td', {}, bar), h('td', {}, item.fidelity || '–'), h('td', {}, exit), h('td', {}, feasible),
    h('td', { class: 'muted' }, when(item.created_at)));
  return {
    tr,
    update(ev) {
      replace(status, badge(ev.status));
      setProgress(bar, ev.progress);
    },
  };
}

// --- new case form ----------------------------------------------------------------------

function newCaseForm() {
  let doc = null;
  const inputs = new Map(); // path → {input, error, field}
  const editor = h('textarea', { id: 'case-json', class: 'json', spellcheck: 'false', rows: 18 });
  const editorErrors = h('ul', { class: 'field-errors', id: 'case-json-errors' });
  const message = h('p', { class: 'message', id: 'case-message' });
  const submit = h('button', { type: 'submit', class: 'primary', id: 'submit-case' }, 'Submit case');

  const fields = FORM_FIELDS.map((field) => {
    const input = field.kind === 'select'
      ? h('select', { name: field.path }, field.options.map((o) => h('option', { value: o }, o)))
      : h('input', { name: field.path, type: field.kind === 'text' ? 'text' : 'number', step: 'any' });
    const error = h('div', { class: 'field-error' });
    input.addEventListener('input', () => {
      if (!doc) return;
      setPath(doc, field.path, readField(field, input));
      editor.value = JSON.stringify(doc, null, 2);
    });
    inputs.set(field.path, { input, error, field });
    const unit = field.unit ? h('span', { class: 'unit' }, UNITS[field.unit].label) : null;
    return h('label', { class: 'field', dataset: { path: field.path } },
      h('span', { class: 'field-label' }, field.label), h('span', { class: 'field-input' }, input, unit), error);
  });

  editor.addEventListener('input', () => {
    try {
      doc = JSON.parse(editor.value);
      replace(editorErrors);
      fillFields();
    } catch (err) {
      replace(editorErrors, h('li', {}, `JSON: ${err.message}`));
    }
  });

  function fillFields() {
    for (const { input, field } of inputs.values()) {
      const value = getPath(doc, field.path);
      if (value === undefined) input.value = '';
      else if (field.unit) input.value = num(value * UNITS[field.unit].scale, 6);
      else input.value = value;
    }
  }

  function clearErrors() {
    for (const { error } of inputs.values()) replace(error);
    for (const el of document.querySelectorAll('.field.invalid')) el.classList.remove('invalid');
    replace(editorErrors);
    replace(message);
    message.className = 'message';
  }

  function showErrors(errors) {
    for (const err of errors) {
      const target = inputs.get(err.path);
      if (target) {
        target.error.append(h('div', {}, err.message));
        target.error.parentElement.classList.add('invalid');
      } else {
        editorErrors.append(h('li', {}, h('code', {}, err.path || '(document)'), ' ', err.message));
        editor.closest('details').open = true;
      }
    }
  }

  async function onSubmit(ev) {
    ev.preventDefault();
    clearErrors();
    let body;
    try {
      body = JSON.parse(editor.value);
    } catch (err) {
      replace(editorErrors, h('li', {}, `JSON: ${err.message}`));
      return;
    }
    submit.disabled = true;
    const res = await api('/api/v1/cases', { method: 'POST', body });
    submit.disabled = false;
    if (res.ok) {
      location.hash = `#/cases/${res.body.id}`;
      return;
    }
    message.className = 'message error';
    message.textContent = fieldErrorSummary(res);
    if (res.status === 422 && Array.isArray(res.body?.errors)) showErrors(res.body.errors);
  }

  async function loadExample() {
    const res = await api('/api/v1/example');
    if (!res.ok) {
      message.className = 'message error';
      message.textContent = `Could not load the reference case: ${problemText(res)}`;
      return;
    }
    doc = res.body;
    editor.value = JSON.stringify(doc, null, 2);
    clearErrors();
    fillFields();
  }

  loadExample();
  return h('form', { id: 'new-case', onsubmit: onSubmit, novalidate: true },
    h('div', { class: 'panel-head' }, h('h2', {}, 'New case'), h('span', { class: 'spacer' }),
      h('button', { type: 'button', class: 'link', onclick: loadExample }, 'reset to reference')),
    h('div', { class: 'fields' }, fields),
    h('details', { class: 'json-details' }, h('summary', {}, 'Full case document (JSON, SI units)'), editor),
    editorErrors, message, h('div', { class: 'actions' }, submit));
}

function readField(field, input) {
  if (field.kind === 'text' || field.kind === 'select') return input.value;
  const value = Number(input.value);
  if (input.value === '' || !Number.isFinite(value)) return input.value; // the service names the field
  return value / UNITS[field.unit].scale;
}
