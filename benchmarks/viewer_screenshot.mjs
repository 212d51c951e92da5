// Screenshots of a recording in Rerun's web viewer, rendered by headless Chromium with
// software GL (benchmarks/viewer_screenshot.py starts the viewer's server and calls this).
//
//   node benchmarks/viewer_screenshot.mjs URL OUT_DIR [WAIT_S] [WIDTH] [HEIGHT]
//
// Needs playwright-core (NODE_PATH or a node_modules beside the script) and a Chromium
// (CHROMIUM, default /usr/bin/chromium). Writes OUT_DIR/viewer.png (the whole window) and
// one PNG per quarter of it (viewer_<row>_<col>.png, 2x zoomed) for reading small text.
import { createRequire } from "node:module";
import fs from "node:fs";
import path from "node:path";

const require = createRequire(import.meta.url);
let playwright;
try {
  playwright = require("playwright-core");
} catch {
  const roots = (process.env.NODE_PATH || "").split(path.delimiter).filter(Boolean);
  for (const root of roots) {
    try {
      playwright = require(path.join(root, "playwright-core"));
      break;
    } catch {}
  }
}
if (!playwright) {
  console.error("playwright-core not found: npm install playwright-core, or set NODE_PATH");
  process.exit(2);
}

const [url, outDir, waitArg, wArg, hArg] = process.argv.slice(2);
if (!url || !outDir) {
  console.error("usage: node viewer_screenshot.mjs URL OUT_DIR [WAIT_S] [WIDTH] [HEIGHT]");
  process.exit(2);
}
const waitS = Number(waitArg || 60);
const width = Number(wArg || 1600);
const height = Number(hArg || 1000);
fs.mkdirSync(outDir, { recursive: true });
// launch() gives the browser a fresh profile of its own (a new temporary user-data-dir)
const browser = await playwright.chromium.launch({
  headless: true,
  executablePath: process.env.CHROMIUM || "/usr/bin/chromium",
  args: [
    "--no-sandbox",
    "--disable-gpu",
    "--use-gl=angle",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
  ],
});
try {
  const page = await browser.newPage({ viewport: { width, height }, deviceScaleFactor: 1 });
  page.on("console", (msg) => {
    if (msg.type() === "error") console.error(`[page] ${msg.text()}`);
  });
  await page.goto(url, { waitUntil: "load", timeout: 120000 });
  // the wasm viewer loads, connects to the relay and lays out the blueprint: no DOM event
  // says it is done, so wait a fixed time (software GL: ~30-60 s)
  await page.waitForTimeout(waitS * 1000);
  const full = path.join(outDir, "viewer.png");
  await page.screenshot({ path: full, timeout: 180000 });
  console.log(full);
  const hw = Math.floor(width / 2);
  const hh = Math.floor(height / 2);
  for (const [r, c] of [[0, 0], [0, 1], [1, 0], [1, 1]]) {
    const out = path.join(outDir, `viewer_${r}_${c}.png`);
    await page.screenshot({ path: out, clip: { x: c * hw, y: r * hh, width: hw, height: hh }, timeout: 180000 });
    console.log(out);
  }
} finally {
  await browser.close();
}
