// The browser test of heatseek's page: Debian's chromium, headless, driven
// by playwright-core, against a real server the Rust test started.
// Environment: BASE (server URL), QUERY (a model whose class is EXPECT),
// BROKEN (a broken model), OUT (screenshot folder), CHROMIUM (binary).
import { chromium } from 'playwright-core';
import fs from 'node:fs';
import path from 'node:path';

const { BASE, QUERY, BROKEN, EXPECT, OUT } = process.env;
const executablePath = process.env.CHROMIUM || '/usr/bin/chromium';
fs.mkdirSync(OUT, { recursive: true });

function check(cond, message) {
  if (!cond) throw new Error(`check failed: ${message}`);
  console.log(`ok: ${message}`);
}

const browser = await chromium.launch({
  executablePath,
  // WebGL through SwiftShader, the CPU renderer chromium ships.
  args: ['--no-sandbox', '--use-angle=swiftshader', '--enable-unsafe-swiftshader', '--ignore-gpu-blocklist'],
});
try {
  const page = await browser.newPage({ viewport: { width: 1100, height: 860 } });
  const pageErrors = [];
  page.on('pageerror', (e) => pageErrors.push(e.message));
  page.on('console', (m) => { if (m.type() === 'error') console.log(`console: ${m.text()}`); });
  await page.goto(BASE);
  await page.waitForFunction(() => !document.querySelector('#vocabulary').textContent.endsWith('…'));

  // Drop the query model onto the drop zone.
  const b64 = fs.readFileSync(QUERY).toString('base64');
  const dataTransfer = await page.evaluateHandle(({ b64, name }) => {
    const bin = atob(b64);
    const bytes = new Uint8Array(bin.length);
    for (let i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
    const dt = new DataTransfer();
    dt.items.add(new File([bytes], name));
    return dt;
  }, { b64, name: path.basename(QUERY) });
  await page.dispatchEvent('#drop', 'drop', { dataTransfer });
  await page.waitForSelector('#results .result-card', { timeout: 120000 });
  const names = await page.$$eval('#results .result-card .name', (els) => els.map((e) => e.textContent));
  check(names.length > 3, `${names.length} results shown`);
  check(names[0].startsWith(EXPECT), `the top result ${names[0]} is a ${EXPECT}`);
  await page.waitForFunction(() => {
    const img = document.querySelector('#results .result-card img');
    return img && img.complete && img.naturalWidth > 0;
  }, null, { timeout: 30000 });
  check(true, 'the top result\'s thumbnail loaded');
  await page.screenshot({ path: path.join(OUT, 'search.png'), fullPage: true });

  // The 3D view: the canvas must show the model, not the background.
  await page.click('#results .result-card');
  await page.waitForSelector('#viewer-canvas[data-state="ready"]', { timeout: 60000 });
  await page.waitForTimeout(800);
  const stats = () => page.evaluate(() => {
    const c = document.querySelector('#viewer-canvas canvas');
    const tmp = document.createElement('canvas');
    tmp.width = c.width; tmp.height = c.height;
    const ctx = tmp.getContext('2d');
    ctx.drawImage(c, 0, 0);
    const d = ctx.getImageData(0, 0, tmp.width, tmp.height).data;
    let shape = 0, red = 0, blue = 0;
    for (let i = 0; i < d.length; i += 4) {
      const [r, g, b] = [d[i], d[i + 1], d[i + 2]];
      if (Math.abs(r - 0xee) + Math.abs(g - 0xf0) + Math.abs(b - 0xf3) > 30) shape++;
      if (r > b + 60) red++;
      if (b > r + 60) blue++;
    }
    const n = d.length / 4;
    return { shape: shape / n, red: red / n, blue: blue / n };
  });
  const plain = await stats();
  check(plain.shape > 0.02, `the 3D view drew the model (${(100 * plain.shape).toFixed(1)}% of the canvas)`);
  await page.screenshot({ path: path.join(OUT, 'viewer.png') });

  // Heat kernel signature as vertex colours.
  await page.check('#hks');
  await page.waitForSelector('#viewer-canvas[data-state="hks-ready"]', { timeout: 120000 });
  await page.waitForTimeout(800);
  const hks = await stats();
  await page.screenshot({ path: path.join(OUT, 'viewer-hks.png') });
  // The plain material is a cool grey; HKS colours bring warm ones.
  check(plain.red < 0.0005 && hks.red > 0.005, `HKS colours drawn (warm pixels ${(100 * plain.red).toFixed(2)}% → ${(100 * hks.red).toFixed(1)}%)`);
  await page.click('#viewer-close');

  // An error from the API is shown as a readable message.
  await page.setInputFiles('#file', BROKEN);
  await page.waitForSelector('#error:not([hidden])', { timeout: 30000 });
  const message = await page.textContent('#error-text');
  check(/truncated/i.test(message), `the error is shown: "${message}"`);
  await page.screenshot({ path: path.join(OUT, 'error.png') });

  // The library tab lists the shapes with their pictures.
  await page.click('[data-tab="library"]');
  await page.waitForSelector('#library .result-card');
  const count = await page.$$eval('#library .result-card', (els) => els.length);
  check(count >= 9, `the library shows ${count} shapes`);
  check(pageErrors.length === 0, `no script errors (${pageErrors.join('; ')})`);

  // A narrow screen: nothing wider than the viewport.
  const phone = await browser.newPage({ viewport: { width: 390, height: 844 } });
  await phone.goto(BASE);
  await phone.setInputFiles('#file', QUERY);
  await phone.waitForSelector('#results .result-card', { timeout: 120000 });
  const overflow = await phone.evaluate(() => document.documentElement.scrollWidth - window.innerWidth);
  check(overflow <= 1, `the page fits a 390 px wide screen (overflow ${overflow} px)`);
  await phone.screenshot({ path: path.join(OUT, 'narrow.png'), fullPage: true });
} finally {
  await browser.close();
}
