// The live bench (#/bench) in headless Chromium against the real server. Run by
// `cargo test --test service browser::bench`.
//
// Opens a design from its link; moves the braking-length slider 30 times, after each
// move waits for the exit-speed metric to change, checks that the verdict follows the
// design (feasible at 3020 mm, infeasible at 2720 mm: positions found with `catapult
// run`), and prints the p50 and p95 times from input to redraw; a burst of moves is
// coalesced and ends on the last position; arrow keys step the slider; a bad value is
// shown at its field; the tolerance band shades the charts and its verdict is the worst
// scenario's; "Keep this design" makes a case with the same metrics; "Optimise from
// here" opens the study form pre-filled; reset returns to the reference case.

import assert from 'node:assert/strict';
import fs from 'node:fs';
import { BASE, drawnPixels, runInChromium, shot, step } from './support.mjs';

/** RV2 re-opening 50 ms after the switch, large relief valves (the optimum of
 *  examples/study-nelder-mead-rv2-delay.json), braking length 2720 mm. */
const DESIGN = 'control.rv2_reopen.trigger=delay&control.rv2_reopen.time=0.05'
  + '&valves.rv1.diameter=0.0545&valves.rv2.diameter=0.0949&control.braking_length=2.72';
const FEASIBLE_MM = 3020;
const INFEASIBLE_MM = 2720;
const SLIDER = 'input[type="range"][data-path="control.braking_length"]';
/** The issue's target is a p95 from input to redraw of at most 100 ms on this machine
 *  (2 cores): the test prints the figures. Its assertion only guards against a gross
 *  regression (requests queued behind each other, a solve on the job queue), since other
 *  work on the machine stretches every hop; CATAPULT_BENCH_P95_MS=100 asserts the target
 *  on an idle machine. */
const P95_LIMIT_MS = Number(process.env.CATAPULT_BENCH_P95_MS || 1000);

const quantile = (xs, q) => {
  const s = [...xs].sort((a, b) => a - b);
  return s[Math.min(s.length - 1, Math.ceil(q * s.length) - 1)];
};

async function bench(page) {
  return page.evaluate(() => ({
    verdict: document.querySelector('#bench-verdict').dataset.verdict,
    exit: document.querySelector('[data-metric="uav_exit_speed"]').dataset.value,
    exitText: document.querySelector('[data-metric="uav_exit_speed"]').textContent,
    impact: Number(document.querySelector('[data-metric="impact_speed"]').dataset.value),
    bounce: Number(document.querySelector('[data-metric="bounce_back"]').dataset.value),
    slider: document.querySelector('input[type="range"][data-path="control.braking_length"]').value,
    hash: location.hash,
  }));
}

/**
 * Set the slider to `value` as a drag does (value, then an input event) and resolve, in
 * page time, once the exit-speed metric has changed and the next frame is painted.
 */
function moveAndTime(page, value) {
  return page.evaluate((v) => new Promise((resolve, reject) => {
    const slider = document.querySelector('input[type="range"][data-path="control.braking_length"]');
    const metric = document.querySelector('[data-metric="uav_exit_speed"]');
    const before = metric.dataset.value;
    const timer = setTimeout(() => reject(new Error(`exit speed unchanged 10 s after moving to ${v}`)), 10_000);
    const observer = new MutationObserver(() => {
      if (metric.dataset.value === before) return;
      observer.disconnect();
      requestAnimationFrame(() => {
        clearTimeout(timer);
        resolve(performance.now() - started);
      });
    });
    observer.observe(metric, { attributes: true, childList: true, characterData: true, subtree: true });
    const started = performance.now();
    slider.value = String(v);
    slider.dispatchEvent(new Event('input', { bubbles: true }));
  }), value);
}

async function openBench(page, query = '') {
  await page.goto(`${BASE}/?load=${Date.now()}#/bench${query ? `?${query}` : ''}`);
  await page.waitForFunction(() => ['feasible', 'infeasible'].includes(document.querySelector('#bench-verdict')?.dataset.verdict));
  await page.locator('#bench-charts .uplot').nth(3).waitFor();
}

async function testSliderMoves(page) {
  await page.goto(`${BASE}/?load=${Date.now()}#/cases`);
  await page.locator('#nav-bench').click();
  await page.waitForURL(/#\/bench$/);
  await page.locator('#bench-verdict[data-verdict]').waitFor();
  step('the header links to the bench');

  await openBench(page, DESIGN);
  const first = await bench(page);
  assert.equal(first.slider, String(INFEASIBLE_MM), 'the link sets the braking length');
  assert.equal(await page.locator('#bench-trigger').inputValue(), 'delay', 'the link sets the re-open trigger');
  assert.equal(await page.locator('input[data-path="control.rv2_reopen.time"]').inputValue(), '50', 'in ms');
  assert.equal(first.verdict, 'infeasible', `${INFEASIBLE_MM} mm is infeasible (${JSON.stringify(first)})`);

  const times = [];
  const seen = new Map();
  for (let k = 1; k <= 30; k += 1) {
    const mm = INFEASIBLE_MM + 20 * k;
    times.push(await moveAndTime(page, mm));
    const now = await bench(page);
    assert.equal(now.slider, String(mm));
    assert.ok(now.hash.includes(`control.braking_length=${mm / 1000}`), `the URL follows the design: ${now.hash}`);
    // the verdict is the constraints' (limits 1.1 m/s, 5 mm) on the metrics shown
    const within = now.impact <= 1.1 && now.bounce <= 0.005;
    assert.equal(now.verdict, within ? 'feasible' : 'infeasible', `verdict at ${mm} mm: ${JSON.stringify(now)}`);
    seen.set(mm, now);
  }
  assert.equal(seen.get(FEASIBLE_MM).verdict, 'feasible', `${FEASIBLE_MM} mm is feasible`);
  assert.ok([...seen.values()].some((s) => s.verdict === 'infeasible'), 'and others are not');
  const exits = [...seen.values()].map((s) => Number(s.exit));
  assert.ok(exits.every((v, i) => i === 0 || v < exits[i - 1]), 'a longer braking length switches earlier: a slower launch');
  const p50 = quantile(times, 0.5);
  const p95 = quantile(times, 0.95);
  console.log(`bench input-to-redraw over 30 slider moves: p50 ${p50.toFixed(1)} ms, p95 ${p95.toFixed(1)} ms, max ${Math.max(...times).toFixed(1)} ms (target p95 <= 100 ms)`);
  const parts = await page.evaluate(() => ({ answers: window.__bench.answers.slice(-30), solves: window.__bench.solves.slice(-30) }));
  console.log(`  of which: request to answer p50 ${quantile(parts.answers, 0.5).toFixed(1)} ms (p95 ${quantile(parts.answers, 0.95).toFixed(1)}), `
    + `the solve on the server p50 ${quantile(parts.solves, 0.5).toFixed(1)} ms (p95 ${quantile(parts.solves, 0.95).toFixed(1)})`);
  assert.ok(p95 <= P95_LIMIT_MS, `p95 ${p95.toFixed(1)} ms > ${P95_LIMIT_MS} ms`);
  const pixels = await drawnPixels(page, '#bench-charts .uplot canvas');
  for (const n of pixels) assert.ok(n > 500, `every chart is drawn (${pixels})`);
  // back to the feasible position, for the screenshot
  await moveAndTime(page, FEASIBLE_MM);
  await shot(page, 'bench');
}

/** A burst of moves without waiting: fewer requests than moves, and the last one shown. */
async function testCoalescing(page) {
  await openBench(page, DESIGN);
  const before = await page.evaluate(() => window.__bench.requests);
  await page.evaluate(async () => {
    const slider = document.querySelector('input[type="range"][data-path="control.braking_length"]');
    for (let k = 1; k <= 30; k += 1) {
      slider.value = String(2720 + 10 * k);
      slider.dispatchEvent(new Event('input', { bubbles: true }));
      await new Promise((r) => setTimeout(r, 2)); // faster than a preview
    }
  });
  const target = 3020;
  const expected = await page.evaluate(async (mm) => {
    const doc = await (await fetch('/api/v1/example')).json();
    doc.control.braking_length = mm / 1000;
    doc.control.rv2_reopen = { trigger: 'delay', time: 0.05 };
    doc.valves.rv1.diameter = 0.0545;
    doc.valves.rv2.diameter = 0.0949;
    const res = await fetch('/api/v1/preview', { method: 'POST', headers: { 'content-type': 'application/json' }, body: JSON.stringify({ case: doc }) });
    return (await res.json()).metrics.uav_exit_speed;
  }, target);
  await page.waitForFunction((v) => document.querySelector('[data-metric="uav_exit_speed"]').dataset.value === String(v), expected, { timeout: 10_000 });
  await page.waitForFunction(() => window.__bench.requests > 0 && document.querySelector('#bench-status').textContent.includes('redraw'));
  const stats = await page.evaluate(() => ({ requests: window.__bench.requests, shown: window.__bench.shown, stale: window.__bench.stale }));
  const sent = stats.requests - before;
  step(`30 moves in a burst: ${sent} requests sent, ${stats.stale} stale answers dropped; shows ${target} mm`);
  assert.ok(sent < 30, `requests are coalesced (${sent} for 30 moves)`);
  assert.equal((await bench(page)).verdict, 'feasible');
}

async function testKeysAndErrors(page) {
  await openBench(page, DESIGN);
  const slider = page.locator(SLIDER);
  await slider.focus();
  const before = (await bench(page)).exit;
  await page.keyboard.press('ArrowRight');
  await page.keyboard.press('ArrowRight');
  await page.waitForFunction((b) => document.querySelector('[data-metric="uav_exit_speed"]').dataset.value !== b, before);
  const after = await bench(page);
  assert.equal(after.slider, String(INFEASIBLE_MM + 20), 'two arrow presses step the slider twice (10 mm each)');
  step(`arrow keys: ${INFEASIBLE_MM} → ${after.slider} mm, exit speed ${after.exitText}`);

  const number = page.locator('input[data-path-number="valves.rv1.diameter"]');
  await number.fill('0');
  const error = page.locator('.bench-field[data-path="valves.rv1.diameter"] .field-error');
  await error.filter({ hasText: /\S/ }).waitFor({ timeout: 10_000 });
  step(`422 shown at its field: "${(await error.textContent()).trim()}"`);
  assert.equal(await page.locator('#bench-verdict').getAttribute('data-verdict'), after.verdict, 'the last valid result stays');
  await number.fill('54.5');
  await page.waitForFunction(() => document.querySelector('.bench-field[data-path="valves.rv1.diameter"] .field-error').textContent === '', null, { timeout: 10_000 });
}

async function testBand(page) {
  await openBench(page, DESIGN.replace('braking_length=2.72', `braking_length=${FEASIBLE_MM / 1000}`));
  assert.equal((await bench(page)).verdict, 'feasible', 'nominal design feasible');
  const plain = await drawnPixels(page, '#bench-charts .uplot canvas');
  await page.locator('#bench-band-on').check();
  await page.waitForFunction(() => /scenarios/.test(document.querySelector('#bench-verdict .verdict-limit').textContent));
  const shown = await bench(page);
  assert.ok(shown.hash.includes('band=1'), 'the band is in the URL');
  // the verdict is the worst scenario's, as the preview API computes it
  const api = await page.evaluate(async () => {
    const doc = await (await fetch('/api/v1/example')).json();
    Object.assign(doc.control, { braking_length: 3.02, rv2_reopen: { trigger: 'delay', time: 0.05 } });
    doc.valves.rv1.diameter = 0.0545;
    doc.valves.rv2.diameter = 0.0949;
    const box = (path, v, f) => ({ path, lower: v * (1 - f), upper: v * (1 + f) });
    const robustness = { parameters: [box('valves.supply.delay', 0.015, 0.1), box('valves.rv1.delay', 0.015, 0.1), box('valves.rv2.delay', 0.015, 0.1), box('receiver.pressure', 1e6, 0.02)], scenarios: 'corners' };
    const res = await fetch('/api/v1/preview', { method: 'POST', headers: { 'content-type': 'application/json' }, body: JSON.stringify({ case: doc, robustness }) });
    const body = await res.json();
    return { feasible: body.robust.feasible, scenarios: body.robust.scenarios.length, infeasible: body.robust.scenarios.filter((s) => !s.feasible).length };
  });
  step(`band: ${api.scenarios} scenarios, ${api.infeasible} infeasible; verdict ${shown.verdict}`);
  assert.equal(shown.verdict, api.feasible ? 'feasible' : 'infeasible', 'the verdict is the worst scenario\'s');
  assert.equal(api.scenarios, 17, 'the nominal point and 2^4 corners');
  const spread = await page.locator('[data-metric-spread="uav_exit_speed"]').textContent();
  assert.match(spread, /…/, 'each metric shows its spread');
  const banded = await drawnPixels(page, '#bench-charts .uplot canvas');
  step(`drawn pixels without → with the band: ${plain.join(', ')} → ${banded.join(', ')}`);
  assert.ok(banded.some((n, i) => n > plain[i] * 1.05), 'the band shades the charts');
  // input to redraw with the band (17 runs a move): measured, not asserted
  const bandTimes = [];
  for (let k = 1; k <= 10; k += 1) bandTimes.push(await moveAndTime(page, FEASIBLE_MM + 10 * (k % 2 ? 1 : 0)));
  console.log(`bench input-to-redraw with the band (17 scenarios) over 10 moves: p50 ${quantile(bandTimes, 0.5).toFixed(1)} ms, p95 ${quantile(bandTimes, 0.95).toFixed(1)} ms`);
  const file = await shot(page, 'bench-band');
  if (process.env.CATAPULT_BENCH_SCREENSHOT) fs.copyFileSync(file, process.env.CATAPULT_BENCH_SCREENSHOT);
}

async function testActions(page) {
  await openBench(page, DESIGN.replace('braking_length=2.72', `braking_length=${FEASIBLE_MM / 1000}`));
  const shown = await bench(page);
  await page.locator('#bench-keep').click();
  const link = page.locator('#bench-keep-link');
  await link.waitFor({ timeout: 10_000 });
  await link.click();
  await page.waitForURL(/#\/cases\/[^/]+$/);
  await page.locator('#metrics').waitFor({ timeout: 120_000 });
  const caseExit = await page.locator('#metrics .metric', { hasText: 'UAV exit speed' }).locator('.metric-value').textContent();
  step(`kept as a case: exit speed ${caseExit} (bench ${shown.exitText})`);
  assert.equal(caseExit, shown.exitText, 'the kept case has the bench\'s metrics');
  assert.equal(await page.locator('#verdicts .verdict.overall .verdict-value').textContent(), 'feasible');

  await openBench(page, DESIGN.replace('braking_length=2.72', `braking_length=${FEASIBLE_MM / 1000}`));
  await page.locator('#bench-optimise').click();
  await page.waitForURL(/#\/studies$/);
  await page.waitForFunction(() => document.querySelector('#study-json')?.value.includes('"variables"'));
  const study = JSON.parse(await page.locator('#study-json').inputValue());
  const paths = study.variables.map((v) => v.path);
  step(`study form pre-filled: ${paths.join(', ')}`);
  assert.equal(study.case.control.braking_length, 3.02, 'the study starts from this case');
  assert.deepEqual(study.case.control.rv2_reopen, { trigger: 'delay', time: 0.05 });
  for (const p of ['control.braking_length', 'valves.rv1.diameter', 'valves.rv2.diameter', 'control.rv2_reopen.time', 'valves.rv2.delay']) {
    assert.ok(paths.includes(p), `variable ${p}`);
  }
  assert.equal(study.variables.find((v) => v.path === 'control.braking_length').initial, 3.02);
  assert.deepEqual(study.constraints.map((c) => c.metric), ['impact_speed', 'bounce_back'], 'the default constraints');

  await openBench(page, DESIGN);
  await page.locator('#bench-reset').click();
  await page.waitForFunction(() => location.hash === '#/bench');
  await page.waitForFunction(() => document.querySelector('#bench-trigger').value === 'stop');
  assert.equal(await page.locator(SLIDER).inputValue(), '720', 'reset: the reference braking length');
  assert.equal(await page.locator('input[data-path="control.rv2_reopen.time"]').isVisible(), false, 'the delay slider hides with its trigger');
}

runInChromium('bench browser test', [['slider moves', testSliderMoves], ['coalescing', testCoalescing],
  ['keys and errors', testKeysAndErrors], ['tolerance band', testBand], ['actions', testActions]]);
