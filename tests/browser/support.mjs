// Shared by the browser tests: the server's URL, headless Chromium, screenshots, and
// reading canvases.

import { chromium } from 'playwright-core';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

export const BASE = process.env.CATAPULT_URL;
if (!BASE) {
  console.error('CATAPULT_URL is not set (cargo test --test service browser:: sets it)');
  process.exit(2);
}
const CHROMIUM = process.env.CHROMIUM || '/usr/bin/chromium';
const HERE = path.dirname(fileURLToPath(import.meta.url));
export const SHOTS = path.join(HERE, 'screenshots');
fs.mkdirSync(SHOTS, { recursive: true });

export function step(text) {
  console.log(`· ${text}`);
}

export async function shot(page, name, options = {}) {
  const file = path.join(SHOTS, `${name}.png`);
  await page.screenshot({ path: file, fullPage: true, ...options });
  step(`screenshot ${path.relative(process.cwd(), file)}`);
  return file;
}

/** Number of pixels of each canvas that are drawn (not transparent, not white). */
export function drawnPixels(page, selector) {
  return page.$$eval(selector, (canvases) => canvases.map((c) => {
    const data = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
    let n = 0;
    for (let i = 0; i < data.length; i += 4) {
      if (data[i + 3] > 0 && !(data[i] > 245 && data[i + 1] > 245 && data[i + 2] > 245)) n += 1;
    }
    return n;
  }));
}

/**
 * Run `tests` ([name, async (page) => …] pairs) in one headless Chromium page; fails on
 * any script error in the page. Exits the process with the outcome.
 */
export async function runInChromium(title, tests) {
  const userDataDir = fs.mkdtempSync(path.join(os.tmpdir(), 'catapult-chromium-'));
  const context = await chromium.launchPersistentContext(userDataDir, {
    executablePath: CHROMIUM,
    headless: true,
    viewport: { width: 1440, height: 1000 },
    args: ['--no-sandbox', '--headless', '--disable-gpu', '--disable-quic', '--no-first-run',
      '--disable-background-networking', '--disable-component-update', '--disable-sync'],
  });
  const page = context.pages()[0] || (await context.newPage());
  const pageErrors = [];
  page.on('pageerror', (err) => pageErrors.push(String(err)));
  page.on('console', (msg) => { if (msg.type() === 'error') console.log(`  [browser] ${msg.text()}`); });
  let failed = null;
  try {
    for (const [name, test] of tests) {
      step(`— ${name}`);
      await test(page);
      if (pageErrors.length) throw new Error(`script errors in the page: ${pageErrors.join('; ')}`);
    }
    console.log(`${title}: ok`);
  } catch (err) {
    failed = err;
    await shot(page, 'failure').catch(() => {});
  } finally {
    await context.close().catch(() => {});
    fs.rmSync(userDataDir, { recursive: true, force: true, maxRetries: 5, retryDelay: 200 });
  }
  if (failed) {
    console.error(failed);
    process.exit(1);
  }
}
