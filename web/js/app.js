// The dashboard's shell: hash routing (#/cases, #/cases/ID, #/studies, #/studies/ID,
// #/bench?design),
// the header's live indicators, and a small page context that tidies up on navigation.

import { api, onConnection, setToken, token } from './api.js';
import { h, replace } from './dom.js';
import { renderCases } from './cases.js';
import { renderBench } from './bench.js';
import { renderCase } from './case.js';
import { renderStudies } from './studies.js';
import { renderStudy } from './study.js';
import { on } from './api.js';

const routes = [
  [/^#\/bench(?:\?.*)?$/, renderBench, 'bench'],
  [/^#\/cases\/([^/]+)$/, renderCase, 'cases'],
  [/^#\/studies\/([^/]+)$/, renderStudy, 'studies'],
  [/^#\/studies\/?$/, renderStudies, 'studies'],
  [/^(#\/cases\/?)?$/, renderCases, 'cases'],
];

let cleanups = [];

/** What a page gets: subscriptions and timers that end when the page is left. */
function pageContext() {
  return {
    on(name, fn) {
      cleanups.push(on(name, fn));
    },
    every(ms, fn) {
      const id = setInterval(fn, ms);
      cleanups.push(() => clearInterval(id));
    },
    onLeave(fn) {
      cleanups.push(fn);
    },
  };
}

function route() {
  for (const fn of cleanups) fn();
  cleanups = [];
  const root = document.getElementById('app');
  const hash = location.hash || '#/cases';
  for (const [pattern, render, nav] of routes) {
    const match = hash.match(pattern);
    if (!match) continue;
    for (const a of document.querySelectorAll('[data-nav]')) a.classList.toggle('active', a.dataset.nav === nav);
    replace(root);
    render(root, decodeURIComponent(match[1] || ''), pageContext());
    return;
  }
  replace(root, h('p', { class: 'error' }, `No page at ${hash}`));
}

async function refreshHealth() {
  const el = document.getElementById('health');
  const res = await api('/healthz');
  if (res.ok && res.body) {
    const b = res.body;
    el.textContent = `${b.running ?? 0} running · ${b.queued ?? 0} queued · ${b.workers ?? '?'} workers`;
    el.classList.remove('bad');
  } else {
    el.textContent = 'service unreachable';
    el.classList.add('bad');
  }
}

function setupHeader() {
  const input = document.getElementById('token');
  input.value = token();
  input.addEventListener('change', () => setToken(input.value.trim()));
  onConnection((up) => document.getElementById('live').classList.toggle('up', up));
  refreshHealth();
  setInterval(refreshHealth, 5000);
}

window.addEventListener('hashchange', route);
setupHeader();
route();
