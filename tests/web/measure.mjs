// Frames per second delivered to the page, and the node's real-time factor with and
// without a page attached, in one run (not part of the test suite: it takes a minute).
//
//   cd tests/web && [REPEAT=N] [NO_BROWSER=1] node measure.mjs [SCENE] [SECONDS] [SHOTS_DIR]
//
// REPEAT=0 with SHOTS_DIR takes the screenshots only.
//
// Each run is `fountain run --web 127.0.0.1:0` for SECONDS wall seconds; the real-time
// factor is the node's own "simulated s in wall s" of its last log line. With SHOTS_DIR it
// also saves the README's two screenshots (particles, surface) there.

import { spawn } from "node:child_process";
import net from "node:net";
import fs from "node:fs";
import os from "node:os";
import path from "node:path";
import { fileURLToPath } from "node:url";
import { chromium } from "playwright-core";

const ROOT = path.resolve(path.dirname(fileURLToPath(import.meta.url)), "../..");
const BIN = process.env.FOUNTAIN_BIN ? path.resolve(process.env.FOUNTAIN_BIN) : path.join(ROOT, "target/debug/fountain");
const [scene = "config/fountain.toml", secs = "20", shots] = process.argv.slice(2);
const T = Number(secs) * 1000;
const tmp = fs.mkdtempSync(path.join(os.tmpdir(), "fountain-measure-"));
const nodeToml = path.join(tmp, "node.toml");
fs.writeFileSync(nodeToml, "[ros2]\nenabled = false\n\n[iox2]\nenabled = false\n");
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

/** A WebSocket client that draws nothing: counts the frames it is sent (the server's
 * cost without a browser's rendering on the same CPUs). */
function rawClient(url) {
  const u = new URL(url);
  const s = net.connect(+u.port, u.hostname);
  const c = { frames: 0, close: () => s.destroy() };
  let buf = Buffer.alloc(0), open = false;
  s.on("connect", () => s.write(`GET /ws HTTP/1.1\r\nHost: ${u.host}\r\nOrigin: http://${u.host}\r\n` +
    "Upgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n"));
  s.on("data", (d) => {
    buf = Buffer.concat([buf, d]);
    if (!open) { const i = buf.indexOf("\r\n\r\n"); if (i < 0) return; open = true; buf = buf.subarray(i + 4); }
    for (;;) {
      if (buf.length < 2) return;
      let len = buf[1] & 127, at = 2;
      if (len === 126) { if (buf.length < 4) return; len = buf.readUInt16BE(2); at = 4; }
      else if (len === 127) { if (buf.length < 10) return; len = Number(buf.readBigUInt64BE(2)); at = 10; }
      if (buf.length < at + len) return;
      if ((buf[0] & 15) === 2) c.frames++;
      buf = buf.subarray(at + len);
    }
  });
  return c;
}

async function run(withPage) {
  const child = spawn(BIN, ["run", "--scene", scene, "--node-config", nodeToml, "--web", "127.0.0.1:0"], {
    cwd: ROOT, env: { ...process.env, RUST_LOG: "warn,fountain=info" }, stdio: ["ignore", "pipe", "pipe"],
  });
  let log = "";
  const exited = new Promise((r) => child.on("exit", r));
  const url = await new Promise((resolve, reject) => {
    const take = (d) => { log += d; const m = /web view at (http:\/\/\S+)/.exec(log); if (m) resolve(m[1]); };
    child.stdout.on("data", take); child.stderr.on("data", take);
    exited.then(() => reject(new Error(log)));
  });
  let b = null, fps = null;
  try {
    if (withPage === "raw") {
      const c = rawClient(url);
      await sleep(T);
      fps = c.frames / (T / 1000);
      c.close();
    } else if (withPage) {
      b = await chromium.launch({ executablePath: "/usr/bin/chromium", args: ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"] });
      const page = await b.newPage({ viewport: { width: 1280, height: 720 } });
      await page.goto(url);
      await page.waitForFunction(() => window.fountain.frames > 0, null, { timeout: 120000 });
      const f0 = await page.evaluate(() => window.fountain.frames), t0 = Date.now();
      if (shots) {
        // Let the jet rise, then the two looks.
        // The jet up (3 simulated seconds), however slow the machine.
        await page.waitForFunction(() => window.fountain.diag && window.fountain.diag.time > 3, null, { timeout: 300000 });
        await page.mouse.move(800, 360); await page.mouse.wheel(0, 120); await sleep(500);

        await page.screenshot({ path: path.join(shots, "web_particles.png") });
        await page.getByRole("radio", { name: "Surface" }).check(); await sleep(1500);
        await page.screenshot({ path: path.join(shots, "web_surface.png") });
        await page.getByRole("radio", { name: "Particles" }).check();
      }
      await sleep(Math.max(0, T - (Date.now() - t0)));
      const f1 = await page.evaluate(() => window.fountain.frames);
      fps = (f1 - f0) / ((Date.now() - t0) / 1000);
    } else await sleep(T);
  } finally {
    if (b) await b.close();
    child.kill("SIGTERM");
    await Promise.race([exited, sleep(10000).then(() => child.kill("SIGKILL"))]);
  }
  const m = /stopped after (\d+) steps .* ([\d.]+) simulated s in ([\d.]+) wall s/.exec(log);
  if (!m) throw new Error("no summary line:\n" + log);
  return { steps: +m[1], rtf: +m[2] / +m[3], fps };
}

// Interleaved pairs (no page, a raw client), REPEAT of them (default 1): a shared
// machine's load drifts; the median of each and the ratio of the medians.
const repeat = Number(process.env.REPEAT || 1);
const nones = [], raws = [];
for (let i = 0; i < repeat; i++) { nones.push(await run(false)); raws.push(await run("raw")); }
const med = (xs, k) => { const s = xs.map((x) => x[k]).sort((a, b) => a - b); return s[Math.floor(s.length / 2)]; };
if (repeat === 0) { await run(true); process.exit(0); }  // the screenshots alone
const without = { steps: med(nones, "steps"), rtf: med(nones, "rtf") };
const raw = { steps: med(raws, "steps"), rtf: med(raws, "rtf"), fps: med(raws, "fps") };
console.log("runs, no page:", nones.map((r) => r.rtf.toFixed(3)).join(" "), " raw client:", raws.map((r) => `${r.rtf.toFixed(3)} (${r.fps.toFixed(1)} frames/s)`).join(" "));
const withPage = process.env.NO_BROWSER ? null : await run(true);
console.log(`scene ${scene}, ${secs} s a run, ${os.cpus().length} CPUs (the browser renders in software on the same CPUs)`);
console.log(`| | steps | real-time factor | frames/s at the page |`);
console.log(`|---|---|---|---|`);
console.log(`| no page | ${without.steps} | ${without.rtf.toFixed(3)} | |`);
console.log(`| a client that draws nothing | ${raw.steps} | ${raw.rtf.toFixed(3)} | ${raw.fps.toFixed(1)} |`);
if (withPage) console.log(`| one chromium page | ${withPage.steps} | ${withPage.rtf.toFixed(3)} | ${withPage.fps.toFixed(1)} |`);
console.log(`real-time factor, raw client / no page: ${(raw.rtf / without.rtf).toFixed(3)}` +
  (withPage ? `; chromium page / no page: ${(withPage.rtf / without.rtf).toFixed(3)}` : ""));
fs.rmSync(tmp, { recursive: true, force: true });
