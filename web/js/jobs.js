// What the cases and the studies pages share, written once: a live job list (load, page
// of 50, optional status filter, rows updated from the event stream and the list reloaded
// when a job finishes or appears), a job's status and progress cells, and submitting a
// document (open the job on success, the service's field errors otherwise).

import { api, fieldErrorSummary, problemText } from './api.js';
import { badge, h, progressBar, replace, setProgress, when } from './dom.js';

export const FINISHED = ['succeeded', 'failed', 'cancelled'];

/** A live list of one kind of job.
 *  `kind`: 'case' or 'study' (the event name and the route `#/cases/…`, `#/studies/…`);
 *  `collection`: '/api/v1/cases'; `title`, `id` (the table's), `empty` (text);
 *  `columns`: [{ head, cell(item) → node or text, update?(td, event) }] after Name, Status
 *  and Progress; `filter`: offer the status filter and the total. */
export function jobList(ctx, { kind, collection, title, id, empty, columns, filter = false }) {
  const body = h('tbody');
  const total = h('span', { class: 'muted' });
  const select = filter
    ? h('select', { id: `${kind}-filter`, onchange: () => load() },
      ['', 'queued', 'running', 'succeeded', 'failed', 'cancelled'].map((s) => h('option', { value: s }, s || 'all')))
    : null;
  const span = 3 + columns.length + 1;
  const rows = new Map();

  async function load() {
    const query = select?.value ? `&status=${select.value}` : '';
    const res = await api(`${collection}?limit=50${query}`);
    if (!res.ok) {
      replace(body, h('tr', {}, h('td', { colspan: span, class: 'error' }, problemText(res))));
      return;
    }
    rows.clear();
    replace(body, res.body.items.map((item) => {
      const row = jobRow(kind, item, columns);
      rows.set(item.id, row);
      return row.tr;
    }));
    if (!res.body.items.length) body.append(h('tr', {}, h('td', { colspan: span, class: 'muted' }, empty)));
    if (filter) total.textContent = `${res.body.total} in all`;
  }

  let timer = null;
  ctx.on(kind, (ev) => {
    const row = rows.get(ev.id);
    if (row && !FINISHED.includes(ev.status)) row.update(ev);
    else if (!timer) timer = setTimeout(() => { timer = null; load(); }, 300);
  });
  ctx.every(10000, load);
  load();
  return h('div', {},
    h('div', { class: 'panel-head' }, h('h2', {}, title), h('span', { class: 'spacer' }), filter ? total : null, select),
    h('table', { class: 'table', id },
      h('thead', {}, h('tr', {}, ['Name', 'Status', 'Progress', ...columns.map((c) => c.head), 'Created'].map((c) => h('th', {}, c)))),
      body));
}

/** One row: name (a link to the job), status, progress, the kind's columns, created. */
function jobRow(kind, item, columns) {
  const route = `#/${kind === 'case' ? 'cases' : 'studies'}/`;
  const status = h('td', {}, badge(item.status));
  const bar = progressBar(item.status === 'succeeded' ? 1 : item.progress);
  const cells = columns.map((c) => h('td', {}, c.cell(item)));
  const tr = h('tr', { class: 'clickable', dataset: { id: item.id }, onclick: () => { location.hash = route + item.id; } },
    h('td', {}, h('a', { href: route + encodeURIComponent(item.id) }, item.name || item.id.slice(0, 8))),
    status, h('td', {}, bar), ...cells,
    h('td', { class: 'muted' }, when(item.created_at)));
  return {
    tr,
    update(ev) {
      replace(status, badge(ev.status));
      setProgress(bar, ev.progress);
      columns.forEach((c, i) => c.update?.(cells[i], ev));
    },
  };
}

/** POST a job's document; on success open it, else show the service's answer in
 *  `message` and hand the field errors (422) to `showErrors`. */
export async function submitJob({ collection, kind, body, button, message, showErrors }) {
  button.disabled = true;
  const res = await api(collection, { method: 'POST', body });
  button.disabled = false;
  if (res.ok) {
    location.hash = `#/${kind === 'case' ? 'cases' : 'studies'}/${res.body.id}`;
    return;
  }
  message.className = 'message error';
  message.textContent = fieldErrorSummary(res);
  if (res.status === 422 && Array.isArray(res.body?.errors)) showErrors(res.body.errors);
}
