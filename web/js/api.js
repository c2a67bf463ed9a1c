// The REST client and the one Server-Sent-Events stream the pages listen to.

const TOKEN_KEY = 'catapult.token';

export function token() {
  return localStorage.getItem(TOKEN_KEY) || '';
}

export function setToken(value) {
  if (value) localStorage.setItem(TOKEN_KEY, value);
  else localStorage.removeItem(TOKEN_KEY);
}

/**
 * Call the API. Resolves to {ok, status, body, headers}; `body` is parsed JSON when the
 * response is JSON (problem documents included), else text. Never throws on HTTP errors.
 */
export async function api(path, { method = 'GET', body } = {}) {
  const headers = { Accept: 'application/json' };
  if (body !== undefined) headers['Content-Type'] = 'application/json';
  if (method !== 'GET' && token()) headers.Authorization = `Bearer ${token()}`;
  let response;
  try {
    response = await fetch(path, {
      method,
      headers,
      body: body === undefined ? undefined : typeof body === 'string' ? body : JSON.stringify(body),
    });
  } catch (err) {
    return { ok: false, status: 0, body: { title: 'network error', detail: String(err) } };
  }
  const type = response.headers.get('content-type') || '';
  const parsed = type.includes('json') ? await response.json().catch(() => null) : await response.text();
  return { ok: response.ok, status: response.status, body: parsed, headers: response.headers };
}

/** A one-line message for a failed call (problem+json title/detail). */
export function problemText(res) {
  const b = res.body;
  if (b && typeof b === 'object') return [b.title, b.detail].filter(Boolean).join(': ') || `HTTP ${res.status}`;
  return `HTTP ${res.status}${b ? `: ${String(b).slice(0, 200)}` : ''}`;
}

/** The message above a rejected form: a 422's field errors are shown at the fields. */
export function fieldErrorSummary(res) {
  const errors = res.body?.errors;
  if (res.status !== 422 || !Array.isArray(errors) || !errors.length) return problemText(res);
  const count = errors.length === 1 ? '1 field error' : `${errors.length} field errors`;
  return `${res.body.title || 'Invalid document'}: ${count}, shown at the fields.`;
}

// --- Server-Sent Events -------------------------------------------------------------

const listeners = new Map(); // event name → Set of callbacks
let source = null;
let connected = false;
const statusListeners = new Set();
/** Count of events received by name (shown to the browser test as window.__catapultEvents). */
const received = {};
window.__catapultEvents = received;

function ensureSource() {
  if (source) return;
  source = new EventSource('/api/v1/events');
  source.onopen = () => setConnected(true);
  source.onerror = () => setConnected(false);
  for (const name of ['case', 'study', 'evaluation']) {
    source.addEventListener(name, (ev) => {
      let data;
      try {
        data = JSON.parse(ev.data);
      } catch {
        return;
      }
      received[name] = (received[name] || 0) + 1;
      for (const fn of listeners.get(name) || []) fn(data);
    });
  }
}

function setConnected(value) {
  connected = value;
  for (const fn of statusListeners) fn(value);
}

/** Subscribe to an SSE event (`case`, `study`, `evaluation`); returns the unsubscribe. */
export function on(name, fn) {
  ensureSource();
  if (!listeners.has(name)) listeners.set(name, new Set());
  listeners.get(name).add(fn);
  return () => listeners.get(name).delete(fn);
}

/** Watch the live connection state (for the header's indicator). */
export function onConnection(fn) {
  ensureSource();
  statusListeners.add(fn);
  fn(connected);
}
