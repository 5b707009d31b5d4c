// Screenshot example pages in headless Chromium (three.js on WebGL, software
// rendered): node tools/shoot.mjs URL OUT.png [URL OUT.png ...]
//
//   npm ci --prefix tools        # playwright-core (no browser download) and three
//   CHROMIUM=/usr/bin/chromium   # default; Debian's chromium package
//
// A page signals it has drawn by setting document.title to "ready ...";
// the title is printed with the file name.
import { createRequire } from "node:module";
import { mkdtempSync, rmSync } from "node:fs";
import { tmpdir } from "node:os";
import path from "node:path";

const require = createRequire(import.meta.url);
const { chromium } = require("playwright-core");

const args = process.argv.slice(2);
if (args.length < 2 || args.length % 2) {
  console.error("usage: node shoot.mjs URL OUT.png [URL OUT.png ...]");
  process.exit(2);
}
const profile = mkdtempSync(path.join(tmpdir(), "treesway-chromium-"));
const browser = await chromium.launchPersistentContext(profile, {
  executablePath: process.env.CHROMIUM || "/usr/bin/chromium",
  headless: true,
  args: ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--no-first-run", "--use-angle=swiftshader",
         "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist"],
  viewport: { width: 800, height: 600 },
});
let failed = false;
try {
  for (let i = 0; i < args.length; i += 2) {
    const [url, out] = [args[i], args[i + 1]];
    const page = await browser.newPage();
    const q = new URL(url).searchParams;
    await page.setViewportSize({ width: parseInt(q.get("w") || "800", 10), height: parseInt(q.get("h") || "600", 10) });
    const errors = [];
    page.on("pageerror", (e) => errors.push(String(e)));
    page.on("console", (m) => { if (m.type() === "error") errors.push(m.text()); });
    await page.goto(url);
    try {
      await page.waitForFunction(() => document.title.startsWith("ready"), null, { timeout: 240000 });
    } catch (e) {
      console.error(`shoot: ${url} did not draw: ${errors.join("; ") || e.message}`);
      failed = true;
      continue;
    }
    await page.screenshot({ path: out });
    console.log(JSON.stringify({ out, title: await page.title(), errors }));
    await page.close();
  }
} finally {
  await browser.close();
  rmSync(profile, { recursive: true, force: true });
}
process.exit(failed ? 1 : 0);
