// Opens a cwp report.html in Debian's chromium (headless, with the network cut
// off) and checks what a reader sees: every figure decoded and shown, no
// horizontal overflow at 1280 and 800 px, a table of contents whose links all
// land on a heading, and the configuration in a collapsible block.
//
//   node check-report.mjs REPORT.html [--chromium /usr/bin/chromium] [--screenshot OUT.png]
//
// Prints one line per problem and a summary line; exits 0 when there is none,
// 1 when there is one, 2 on bad arguments or when the browser cannot start.
import { chromium } from 'playwright-core';
import { existsSync } from 'node:fs';
import { resolve } from 'node:path';
import { pathToFileURL } from 'node:url';

const args = process.argv.slice(2);
let report = null;
let executable = '/usr/bin/chromium';
let screenshot = null;
for (let i = 0; i < args.length; ++i) {
  if (args[i] === '--chromium') executable = args[++i];
  else if (args[i] === '--screenshot') screenshot = args[++i];
  else if (!report) report = args[i];
  else {
    console.error(`check-report: error: unexpected argument '${args[i]}'`);
    process.exit(2);
  }
}
if (!report || !existsSync(report)) {
  console.error(`check-report: error: ${report ? report + ': no such file' : 'usage: node check-report.mjs REPORT.html'}`);
  process.exit(2);
}
if (!existsSync(executable)) {
  console.error(`check-report: error: ${executable}: no chromium (apt install chromium)`);
  process.exit(2);
}

let browser;
try {
  browser = await chromium.launch({ executablePath: executable, args: ['--no-sandbox'] });
} catch (e) {
  console.error(`check-report: error: chromium did not start: ${String(e.message).split('\n')[0]}`);
  process.exit(2);
}
const problems = [];
try {
  const context = await browser.newContext({ offline: true, viewport: { width: 1280, height: 900 } });
  const page = await context.newPage();
  const requests = [];
  page.on('request', (r) => { if (!r.url().startsWith('file:') && !r.url().startsWith('data:')) requests.push(r.url()); });
  page.on('pageerror', (e) => problems.push(`script error: ${e.message}`));
  await page.goto(pathToFileURL(resolve(report)).href, { waitUntil: 'load' });
  for (const url of requests) problems.push(`requests ${url} (the report must load offline)`);

  const images = await page.$$eval('img', (imgs) => imgs.map((i) => ({
    alt: i.alt, decoded: i.complete && i.naturalWidth > 0,
    width: i.getBoundingClientRect().width, height: i.getBoundingClientRect().height })));
  if (images.length === 0) problems.push('no figure in the report');
  for (const im of images) {
    if (!im.decoded) problems.push(`figure not decoded: ${im.alt}`);
    else if (im.width < 50 || im.height < 50) problems.push(`figure shown at ${im.width}x${im.height} px: ${im.alt}`);
  }

  const toc = await page.$$eval('nav a[href^="#"]', (links) => links.map((a) => {
    const target = document.getElementById(a.getAttribute('href').slice(1));
    return { href: a.getAttribute('href'), heading: target ? target.tagName : null };
  }));
  if (toc.length < 3) problems.push(`table of contents has ${toc.length} links`);
  for (const l of toc) if (!l.heading || !/^H[1-6]$/.test(l.heading)) problems.push(`contents link ${l.href} lands on no heading`);

  const config = await page.evaluate(() => {
    const d = document.querySelector('details#configuration-block');
    return d ? { open: d.open, text: d.textContent.length } : null;
  });
  if (!config) problems.push('no collapsible configuration block (details#configuration-block)');
  else if (config.open) problems.push('the configuration block is open by default');
  else if (config.text < 10) problems.push('the configuration block is empty');

  for (const width of [1280, 800]) {
    await page.setViewportSize({ width, height: 900 });
    // Open the configuration too: its long lines must wrap, not widen the page.
    await page.evaluate(() => { const d = document.querySelector('details'); if (d) d.open = true; });
    const over = await page.evaluate(() => {
      const doc = document.documentElement;
      const wide = [];
      for (const el of document.body.querySelectorAll('*')) {
        if (el.closest('.scroll')) continue;  // tables scroll inside their own box
        const r = el.getBoundingClientRect();
        if (r.right > doc.clientWidth + 1) wide.push(`${el.tagName.toLowerCase()}${el.id ? '#' + el.id : ''} (${Math.round(r.right)} px)`);
      }
      return { overflow: doc.scrollWidth - doc.clientWidth, wide: wide.slice(0, 5) };
    });
    if (over.overflow > 0 || over.wide.length > 0)
      problems.push(`at ${width} px the page is ${over.overflow} px too wide: ${over.wide.join(', ')}`);
    await page.evaluate(() => { const d = document.querySelector('details'); if (d) d.open = false; });
  }
  if (screenshot) {
    await page.setViewportSize({ width: 1280, height: 900 });
    await page.screenshot({ path: screenshot, fullPage: false });
  }
  for (const p of problems) console.log(p);
  console.log(`check-report: ${images.length} figures, ${toc.length} contents links, ` +
              `${problems.length} problem(s) in ${report}`);
} finally {
  await browser.close();
}
process.exit(problems.length === 0 ? 0 : 1);
