// The cases page: the list with live status, and the new-case form (common fields plus a
// JSON editor for the whole document), with the service's field errors next to fields.

import { api, problemText } from './api.js';
import { fmt, getPath, h, num, replace, setPath, UNITS } from './dom.js';
import { jobList, submitJob } from './jobs.js';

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
  const feasible = (item) => (item.feasible == null ? '–'
    : item.feasible ? h('span', { class: 'ok' }, 'yes') : h('span', { class: 'bad' }, 'no'));
  return jobList(ctx, {
    kind: 'case',
    collection: '/api/v1/cases',
    title: 'Cases',
    id: 'case-list',
    empty: 'No cases yet: submit one.',
    filter: true,
    columns: [
      { head: 'Fidelity', cell: (item) => item.fidelity || '–' },
      { head: 'Exit speed', cell: (item) => (item.metrics ? fmt(item.metrics.uav_exit_speed, 'mps') : '–') },
      { head: 'Feasible', cell: feasible },
    ],
  });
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
    await submitJob({ collection: '/api/v1/cases', kind: 'case', body, button: submit, message, showErrors });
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
