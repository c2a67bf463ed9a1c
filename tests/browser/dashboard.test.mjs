// The dashboard in a real browser against the real server (Debian's headless Chromium,
// driven by playwright-core). Run by `cargo test --test service browser::`, which starts
// `catapult serve` and passes its address in CATAPULT_URL.
//
// Steps: open the dashboard; a bad field gets the service's error next to it; submit the
// reference case and wait for it; the charts are drawn with data; moving the cursor
// changes the readout; an axisymmetric case's field changes with the cursor and plays;
// a 20-sample sweep study shows its evaluations as they arrive. Screenshots go to
// tests/browser/screenshots/. A robust 6-design sweep (RV2's delay ±10 %, the receiver
// ±2 %, corners) draws, per constraint metric, the band of the best to the worst scenario
// with the values the API reports; its screenshot is docs/screenshot-robust-study.png (refreshed with
// UPDATE_DOCS_SCREENSHOTS=1).

import assert from 'node:assert/strict';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { BASE, drawnPixels, runInChromium, shot, step } from './support.mjs';

const CASE_TIMEOUT = 180_000;
const STUDY_TIMEOUT = 300_000;

/** Opens the dashboard at a hash route and waits for the case form's JSON. */
async function openCasesPage(page) {
  await page.goto(`${BASE}/?load=${Date.now()}#/cases`);
  await page.waitForFunction(() => document.querySelector('#case-json')?.value.includes('"valves"'));
}

/** Edits the case document in the JSON editor and returns once the form follows it. */
async function editCaseJson(page, change) {
  await page.evaluate(() => { document.querySelector('#new-case details').open = true; });
  const text = await page.locator('#case-json').inputValue();
  const doc = JSON.parse(text);
  change(doc);
  await page.locator('#case-json').fill(JSON.stringify(doc, null, 2));
}

/** Submits the form and waits until the case page shows a finished case; returns its status. */
async function submitAndWait(page) {
  await page.locator('#submit-case').click();
  await page.waitForURL(/#\/cases\/[^/]+$/);
  const id = decodeURIComponent(page.url().split('#/cases/')[1]);
  step(`case ${id} submitted`);
  await page.waitForFunction(() => {
    const status = document.querySelector('#case-title + .badge')?.dataset.status;
    return ['succeeded', 'failed', 'cancelled'].includes(status);
  }, null, { timeout: CASE_TIMEOUT, polling: 250 });
  const status = await page.locator('#case-title + .badge').getAttribute('data-status');
  return { id, status };
}

/** Moves the mouse to a fraction of the width of chart `index` (0-based). */
async function hoverChart(page, index, fraction) {
  const over = page.locator('#charts .u-over').nth(index);
  await over.scrollIntoViewIfNeeded();
  const box = await over.boundingBox();
  await page.mouse.move(box.x + fraction * box.width, box.y + box.height / 2, { steps: 4 });
  await page.waitForTimeout(120);
}

async function readout(page) {
  return page.$$eval('#readout [data-key]', (els) => Object.fromEntries(els.map((e) => [e.dataset.key, e.textContent])));
}

async function testValidation(page) {
  await openCasesPage(page);
  const rv1 = page.locator('input[name="valves.rv1.diameter"]');
  await rv1.fill('-1');
  await page.locator('#submit-case').click();
  const error = page.locator('.field[data-path="valves.rv1.diameter"] .field-error');
  await error.filter({ hasText: /\S/ }).waitFor({ timeout: 10_000 });
  step(`422 shown at its field: "${(await error.textContent()).trim()}"`);
  assert.ok(page.url().includes('#/cases') && !/#\/cases\/./.test(page.url()), 'an invalid case must not navigate');
  // a field the form does not show: its error is listed by path beside the JSON editor
  await editCaseJson(page, (doc) => { doc.gas.gamma = 0.9; });
  await page.locator('#submit-case').click();
  const listed = page.locator('#case-json-errors li', { hasText: 'gas.gamma' });
  await listed.waitFor({ timeout: 10_000 });
  step(`422 listed by the editor: "${(await listed.textContent()).trim()}"`);
  await shot(page, 'case-form-error');
}

async function testLumpedCase(page) {
  await openCasesPage(page);
  // The series is stored zstd-compressed and sent as stored to a browser that asks for it.
  const seriesResponse = page.waitForResponse((r) => /\/api\/v1\/cases\/[^/]+\/series$/.test(r.url()), { timeout: 60_000 });
  const { status } = await submitAndWait(page);
  if (status !== 'succeeded') {
    const reason = await page.locator('#case-error').textContent().catch(() => '');
    throw new Error(`the reference case ended ${status}: ${reason}`);
  }
  await page.locator('#charts .uplot').nth(3).waitFor();
  const lengths = await page.evaluate(() => window.__catapultCharts.map((u) => u.data[0].length));
  assert.equal(lengths.length, 4, 'four charts');
  for (const n of lengths) assert.ok(n > 10, `every chart has data (rows: ${lengths})`);
  const pixels = await drawnPixels(page, '#charts .uplot canvas');
  for (const n of pixels) assert.ok(n > 500, `every chart canvas is drawn (drawn pixels: ${pixels})`);
  const verdicts = await page.locator('#verdicts .verdict').count();
  assert.ok(verdicts >= 3, 'feasibility and the two mission constraints are shown');
  step(`charts drawn: rows ${lengths.join(', ')}, drawn pixels ${pixels.join(', ')}`);
  const series = await seriesResponse;
  const encoding = (await series.allHeaders())['content-encoding'];
  assert.equal(encoding, 'zstd', 'the series goes out as stored, zstd-compressed');
  step(`series sent with content-encoding ${encoding}`);

  await hoverChart(page, 1, 0.15);
  const early = await readout(page);
  await hoverChart(page, 1, 0.6);
  const late = await readout(page);
  step(`readout t ${early.t} → ${late.t}, x ${early.x} → ${late.x}`);
  assert.notEqual(early.t, late.t, 'the time readout follows the cursor');
  assert.notEqual(early.x, late.x, 'the position readout follows the cursor');
  assert.ok(!late.p_drive.includes('–'), 'the drive pressure readout has a value');
  // one cursor: moving over the pressure chart moves the readout too
  await hoverChart(page, 2, 0.3);
  const third = await readout(page);
  assert.notEqual(third.t, late.t, 'the charts share the cursor');
  const csv = await page.locator('#csv-link').getAttribute('href');
  const res = await page.request.get(`${BASE}${csv}`);
  assert.equal(res.status(), 200, 'CSV download');
  assert.ok((await res.text()).startsWith('t,x,v,a_cart_g,'), 'CSV header');
  await testZoomIsShared(page);
  await hoverChart(page, 1, 0.45);
  await shot(page, 'case-lumped');
}

/** Dragging over one chart zooms every chart to the same time span; a double-click resets. */
async function testZoomIsShared(page) {
  const spans = () => page.evaluate(() => window.__catapultCharts.map((u) => [u.scales.x.min, u.scales.x.max]));
  const full = await spans();
  const over = page.locator('#charts .u-over').nth(0);
  await over.scrollIntoViewIfNeeded();
  const box = await over.boundingBox();
  await page.mouse.move(box.x + 0.2 * box.width, box.y + box.height / 2);
  await page.mouse.down();
  await page.mouse.move(box.x + 0.4 * box.width, box.y + box.height / 2, { steps: 5 });
  await page.mouse.up();
  const zoomed = await spans();
  step(`zoom: ${full[3].map((v) => v.toFixed(1))} → ${zoomed[3].map((v) => v.toFixed(1))} ms`);
  assert.ok(zoomed[0][1] - zoomed[0][0] < 0.5 * (full[0][1] - full[0][0]), 'the dragged chart zooms in');
  for (const span of zoomed) assert.deepEqual(span, zoomed[0], 'every chart shows the same time span');
  await over.dblclick({ position: { x: box.width / 2, y: box.height / 2 } });
  const reset = await spans();
  for (const span of reset) assert.deepEqual(span, full[0], 'a double-click resets every chart');
}

async function testAxisymmetricCase(page) {
  await openCasesPage(page);
  await editCaseJson(page, (doc) => {
    doc.name = 'reference-axisymmetric';
    Object.assign(doc.solver, { fidelity: 'axisymmetric', t_end: 0.05, cells_radial: 6, cell_size: 0.05, frames: 25 });
  });
  const { id, status } = await submitAndWait(page);
  if (status !== 'succeeded') {
    const res = await page.request.get(`${BASE}/api/v1/cases/${id}`);
    const error = String((await res.json()).error || '');
    throw new Error(`the axisymmetric case ended ${status}: ${error}`);
  }
  await page.locator('#field-canvas').waitFor();
  const field = () => page.evaluate(() => ({
    image: document.querySelector('#field-canvas').toDataURL(),
    caption: document.querySelector('#field-caption').textContent,
  }));
  await hoverChart(page, 1, 0.1);
  const early = await field();
  await hoverChart(page, 1, 0.9);
  const late = await field();
  step(`field caption "${early.caption}" → "${late.caption}"`);
  assert.notEqual(early.caption, late.caption, 'the field follows the cursor in time');
  assert.notEqual(early.image, late.image, 'the field picture changes with the cursor');
  const [drawn] = await drawnPixels(page, '#field-canvas');
  assert.ok(drawn > 10_000, `the field is drawn (${drawn} pixels)`);

  await page.locator('#field-scrubber').fill('0');
  const before = await page.locator('#field-canvas').getAttribute('data-frame');
  await page.locator('#field-play').click();
  await page.waitForTimeout(600);
  await page.locator('#field-play').click();
  const after = await page.locator('#field-canvas').getAttribute('data-frame');
  step(`play: frame ${before} → ${after}`);
  assert.ok(Number(after) > Number(before), 'play advances the frames');
  await page.selectOption('#field-quantity', 'T');
  await hoverChart(page, 1, 0.5);
  await shot(page, 'case-axisymmetric');
}

async function testStudy(page) {
  await page.goto(`${BASE}/?load=${Date.now()}#/studies`);
  await page.waitForFunction(() => document.querySelector('#study-json')?.value.includes('"variables"'));
  const doc = JSON.parse(await page.locator('#study-json').inputValue());
  Object.assign(doc, { name: 'browser-sweep', method: 'sweep', samples: 20, max_evaluations: 20 });
  await page.locator('#study-json').fill(JSON.stringify(doc, null, 2));
  await page.locator('#submit-study').click();
  await page.waitForURL(/#\/studies\/[^/]+$/);
  step(`study submitted: ${page.url()}`);
  const rows = page.locator('#evaluations tbody tr');
  const finished = () => ['succeeded', 'failed', 'cancelled'].includes(document.querySelector('#study-title + .badge')?.dataset.status);
  await page.waitForFunction(`(${finished})() || document.querySelectorAll('#evaluations tbody tr').length > 0`,
    null, { timeout: STUDY_TIMEOUT, polling: 250 });
  const firstSeen = await rows.count();
  const statusThen = await page.locator('#study-title + .badge').getAttribute('data-status');
  if (firstSeen > 0) step(`first evaluations shown: ${firstSeen} (study ${statusThen})`);
  await page.waitForFunction(finished, null, { timeout: STUDY_TIMEOUT, polling: 500 });
  const status = await page.locator('#study-title + .badge').getAttribute('data-status');
  const total = await rows.count();
  step(`study ${status} with ${total} evaluations in the table`);
  assert.equal(status, 'succeeded', 'the sweep finishes');
  assert.equal(total, 20, 'every evaluation of the sweep is listed once');
  const live = await page.evaluate(() => window.__catapultEvents);
  step(`server-sent events received: ${JSON.stringify(live)}`);
  assert.ok(live.evaluation >= 1 && live.study >= 1, 'evaluations and study progress arrive live (SSE)');
  const points = await page.$$eval('#scatters .uplot', (els) => els.length);
  assert.equal(points, 1 + doc.variables.length, 'a history chart and one scatter per variable');
  const pixels = await drawnPixels(page, '#scatters .uplot canvas');
  for (const n of pixels) assert.ok(n > 300, `every scatter is drawn (${pixels})`);
  const design = page.locator('#open-best, #open-closest');
  assert.equal(await design.count(), 1, 'the best (or, with none feasible, the closest) design is offered');
  // The study stored the design's result without its series (a study keeps results
  // only): the case page's series is computed on request, and its charts drawn from it.
  const designSeries = page.waitForResponse((r) => /\/api\/v1\/cases\/[^/]+\/series$/.test(r.url()), { timeout: CASE_TIMEOUT });
  await design.click();
  await page.waitForURL(/#\/cases\/[^/]+$/);
  await page.locator('#verdicts').waitFor({ timeout: CASE_TIMEOUT });
  const served = await designSeries;
  assert.equal(served.status(), 200, 'the design\'s series is served');
  assert.ok(served.url().includes(page.url().split('/').pop()), 'the series of the opened case');
  await page.locator('#charts .uplot').nth(3).waitFor();
  const designPixels = await drawnPixels(page, '#charts .uplot canvas');
  for (const n of designPixels) assert.ok(n > 500, `the design's charts are drawn (drawn pixels: ${designPixels})`);
  step(`its case opens with its series computed on request: ${page.url()}, drawn pixels ${designPixels.join(', ')}`);
  await page.goBack();
  await page.locator('#evaluations tbody tr').first().waitFor();
  await shot(page, 'study');
}

/** Metric values in the units the study page shows (m → mm for the bounce-back). */
const SHOWN_SCALE = { impact_speed: 1, bounce_back: 1000 };

/** Pixels of a canvas in the band's translucent red (rgba(220, 38, 38, 0.12) on the
 *  transparent canvas; the lines are opaque). */
function bandPixels(page, selector) {
  return page.$eval(selector, (c) => {
    const data = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
    let n = 0;
    for (let i = 0; i < data.length; i += 4) {
      const [r, g, b, a] = [data[i], data[i + 1], data[i + 2], data[i + 3]];
      if (a > 10 && a < 80 && r > 150 && g < 110 && b < 110) n += 1;
    }
    return n;
  });
}

async function testRobustStudy(page) {
  await page.goto(`${BASE}/?load=${Date.now()}#/studies`);
  await page.waitForFunction(() => document.querySelector('#study-json')?.value.includes('"variables"'));
  const doc = JSON.parse(await page.locator('#study-json').inputValue());
  const delay = doc.case.valves.rv2.delay;
  const pressure = doc.case.receiver.pressure;
  Object.assign(doc, {
    name: 'browser-robust', method: 'sweep', samples: 6, max_evaluations: 6,
    constraints: [{ metric: 'impact_speed', max: 1.1 }, { metric: 'bounce_back', max: 0.005 }],
    robustness: {
      parameters: [
        { path: 'valves.rv2.delay', lower: delay * 0.9, upper: delay * 1.1 },
        { path: 'receiver.pressure', lower: pressure * 0.98, upper: pressure * 1.02 },
      ],
      scenarios: 'corners',
      objective: 'nominal',
    },
  });
  await page.locator('#study-json').fill(JSON.stringify(doc, null, 2));
  await page.locator('#submit-study').click();
  await page.waitForURL(/#\/studies\/[^/]+$/);
  const id = decodeURIComponent(page.url().split('#/studies/')[1]);
  step(`robust study submitted: ${id}`);
  const finished = () => ['succeeded', 'failed', 'cancelled'].includes(document.querySelector('#study-title + .badge')?.dataset.status);
  await page.waitForFunction(finished, null, { timeout: STUDY_TIMEOUT, polling: 500 });
  assert.equal(await page.locator('#study-title + .badge').getAttribute('data-status'), 'succeeded', 'the robust sweep finishes');
  await page.waitForFunction(() => document.querySelectorAll('#evaluations tbody tr').length === 6, null, { timeout: 30_000 });

  const res = await page.evaluate(async (id) => (await fetch(`/api/v1/studies/${encodeURIComponent(id)}/evaluations`)).json(), id);
  const evaluations = (Array.isArray(res) ? res : (res.items ?? res.evaluations)).slice().sort((a, b) => a.index - b.index);
  assert.equal(evaluations.length, 6, 'the API lists the 6 evaluations');
  for (const e of evaluations) assert.equal(e.scenarios?.length, 5, `evaluation ${e.index} ran the nominal point and 4 corners`);
  for (const metric of ['impact_speed', 'bounce_back']) {
    const selector = `#scatters .spread[data-metric="${metric}"]`;
    assert.equal(await page.locator(selector).count(), 1, `a band chart of ${metric}`);
    const drawn = await page.$eval(selector, (el) => el.spreadRows);
    const scale = SHOWN_SCALE[metric];
    const expected = evaluations.filter((e) => e.spread?.[metric]);
    assert.equal(drawn.length, expected.length, `${metric}: one band point per evaluation with a spread`);
    expected.forEach((e, k) => {
      // The API's spread against the scenario runs themselves: worst and best of the metric.
      const values = e.scenarios.map((s) => s.metrics?.[metric]).filter((v) => v != null);
      assert.ok(Math.abs(e.spread[metric].max - Math.max(...values)) <= 1e-12 * Math.max(1, Math.abs(e.spread[metric].max)), `${metric} #${e.index}: the spread's max is the worst scenario's`);
      assert.ok(Math.abs(e.spread[metric].min - Math.min(...values)) <= 1e-12 * Math.max(1, Math.abs(e.spread[metric].min)), `${metric} #${e.index}: the spread's min is the best scenario's`);
      const row = drawn[k];
      assert.equal(row.x, e.index, `${metric}: band point ${k} is evaluation ${e.index}`);
      const close = (a, b) => Math.abs(a - b) <= 1e-9 * Math.max(1, Math.abs(b));
      assert.ok(close(row.max, e.spread[metric].max * scale), `${metric} #${e.index}: band top ${row.max} = worst scenario ${e.spread[metric].max * scale}`);
      assert.ok(close(row.min, e.spread[metric].min * scale), `${metric} #${e.index}: band bottom ${row.min} = best scenario ${e.spread[metric].min * scale}`);
      assert.ok(close(row.nominal, e.metrics[metric] * scale), `${metric} #${e.index}: the line is the nominal value`);
    });
    // How wide the widest band is against the chart's span of values: a band of a quarter
    // of the span or more must show as filled pixels.
    const all = drawn.flatMap((r) => [r.min, r.max, r.nominal]).filter((v) => v != null);
    const span = Math.max(...all) - Math.min(...all);
    const widest = Math.max(...drawn.map((r) => r.max - r.min));
    step(`${metric}: ${drawn.length} band points, widest band ${(widest / span).toFixed(2)} of the span`);
    const band = await bandPixels(page, `${selector} canvas`);
    const [ink] = await drawnPixels(page, `${selector} canvas`);
    step(`${metric}: ${band} band pixels, ${ink} drawn`);
    assert.ok(ink > 300, `the ${metric} chart is drawn (${ink} pixels)`);
    if (widest >= 0.25 * span) assert.ok(band > 50, `the ${metric} band is filled between worst and best (${band} pixels)`);
    for (const e of expected) {
      const text = await page.locator(`#evaluations tbody tr[data-index="${e.index}"] .spread-cell[data-metric="${metric}"]`).textContent();
      const [lo, hi] = text.split('–').map((t) => Number(t.trim()));
      // The table shows 3 significant digits.
      assert.ok(Math.abs(lo - e.spread[metric].min * scale) <= 6e-3 * Math.abs(lo) + 1e-9, `${metric} #${e.index}: table best ${text}`);
      assert.ok(Math.abs(hi - e.spread[metric].max * scale) <= 6e-3 * Math.abs(hi) + 1e-9, `${metric} #${e.index}: table worst ${text}`);
    }
  }
  // The docs' copy is refreshed only when asked (UPDATE_DOCS_SCREENSHOTS=1), so a test
  // run leaves the working tree as it was.
  const docs = path.join(path.dirname(fileURLToPath(import.meta.url)), '../../docs/screenshot-robust-study.png');
  await shot(page, 'robust-study', process.env.UPDATE_DOCS_SCREENSHOTS === '1' ? { path: docs } : {});
}

runInChromium('dashboard browser test', [['validation', testValidation], ['lumped case', testLumpedCase],
  ['axisymmetric case', testAxisymmetricCase], ['study', testStudy], ['robust study', testRobustStudy]]);
