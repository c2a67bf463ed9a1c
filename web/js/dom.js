// DOM and formatting helpers. Every piece of data reaches the page through text nodes
// (`append` of strings / `textContent`): no user text is ever parsed as HTML.

/** Build an element: h('div', {class: 'x', onclick: fn}, 'text', child, …). */
export function h(tag, attrs, ...children) {
  const node = document.createElement(tag);
  for (const [key, value] of Object.entries(attrs || {})) {
    if (value == null || value === false) continue;
    if (key === 'class') node.className = value;
    else if (key.startsWith('on')) node.addEventListener(key.slice(2), value);
    else if (key === 'dataset') Object.assign(node.dataset, value);
    else if (key === 'value') node.value = value;
    else node.setAttribute(key, value === true ? '' : String(value));
  }
  append(node, children);
  return node;
}

function append(node, children) {
  for (const child of children.flat(Infinity)) {
    if (child == null || child === false) continue;
    node.append(child instanceof Node ? child : String(child));
  }
}

/** Replace the children of `node`. */
export function replace(node, ...children) {
  node.replaceChildren();
  append(node, children);
  return node;
}

/** Display units: the data stays SI; these convert for reading. */
export const UNITS = {
  bar: { label: 'bar', scale: 1e-5 },
  mm: { label: 'mm', scale: 1e3 },
  ms: { label: 'ms', scale: 1e3 },
  mps: { label: 'm/s', scale: 1 },
  g: { label: 'g', scale: 1 },
  kg: { label: 'kg', scale: 1 },
  s: { label: 's', scale: 1 },
  K: { label: 'K', scale: 1 },
  none: { label: '', scale: 1 },
};

/** A number for reading: `digits` significant figures, '–' when missing. */
export function num(value, digits = 4) {
  if (value == null || !Number.isFinite(value)) return '–';
  if (value === 0) return '0';
  const magnitude = Math.abs(value);
  if (magnitude >= 1e6 || magnitude < 1e-4) return value.toExponential(digits - 1);
  return Number(value.toPrecision(digits)).toString();
}

/** An SI value in a display unit: fmt(1.2e6, 'bar') → '12 bar'. */
export function fmt(value, unit = 'none', digits = 4) {
  const u = UNITS[unit];
  if (value == null || !Number.isFinite(value)) return '–';
  const scaled = value * u.scale;
  // in a reading unit, anything below a millionth is round-off (a piston "at 1e-19 mm")
  const text = num(Math.abs(scaled) < 1e-6 ? 0 : scaled, digits);
  return u.label ? `${text} ${u.label}` : text;
}

/** Display unit of a case field by its dot path (study variables, form fields). */
export function unitOfPath(path) {
  const leaf = path.split('.').pop();
  if (/pressure/.test(leaf)) return 'bar';
  if (/mass/.test(leaf)) return 'kg';
  if (/(diameter|length|bore|stroke|radius|braking)/.test(leaf)) return 'mm';
  if (/(t_end|delay|time)/.test(leaf)) return 's';
  if (/temperature/.test(leaf)) return 'K';
  return 'none';
}

/** A short date-time for tables. */
export function when(rfc3339) {
  if (!rfc3339) return '–';
  const d = new Date(rfc3339);
  if (Number.isNaN(d.getTime())) return String(rfc3339);
  return d.toLocaleString(undefined, { month: 'short', day: 'numeric', hour: '2-digit', minute: '2-digit', second: '2-digit' });
}

/** A status badge. */
export function badge(status) {
  return h('span', { class: `badge badge-${String(status).replace(/[^a-z]/g, '')}`, 'data-status': status }, status);
}

/** A progress bar (fraction 0..1). */
export function progressBar(fraction) {
  const bar = h('div', { class: 'progress', role: 'progressbar' }, h('div', { class: 'progress-fill' }));
  setProgress(bar, fraction);
  return bar;
}

export function setProgress(bar, fraction) {
  const f = Math.max(0, Math.min(1, Number(fraction) || 0));
  bar.firstChild.style.width = `${(f * 100).toFixed(1)}%`;
  bar.setAttribute('aria-valuenow', f.toFixed(3));
  bar.title = `${Math.round(f * 100)} %`;
}

/** Read and write a dot path in a JSON document. */
export function getPath(doc, path) {
  return path.split('.').reduce((obj, key) => (obj == null ? undefined : obj[key]), doc);
}

export function setPath(doc, path, value) {
  const keys = path.split('.');
  let obj = doc;
  for (const key of keys.slice(0, -1)) {
    if (obj[key] == null || typeof obj[key] !== 'object') obj[key] = {};
    obj = obj[key];
  }
  obj[keys[keys.length - 1]] = value;
}

/** Display unit of a result metric by its docs/model.md name. */
export function unitOfMetric(name) {
  if (/_g$/.test(name)) return 'g';
  if (/pressure/.test(name)) return 'bar';
  if (/(speed)/.test(name)) return 'mps';
  if (/(bounce_back|position)/.test(name)) return 'mm';
  if (/_time$/.test(name)) return 'ms';
  if (name === 'air_used') return 'kg';
  return 'none';
}
