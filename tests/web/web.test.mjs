// The web view (`fountain run --web`, `fountain replay --web`) in a real browser: Debian's
// headless chromium driven by playwright-core, against a running node on loopback (port 0:
// the OS picks a free port, the node's log says which). Every node is stopped by its pid,
// with a timeout, whatever the test's outcome.
//
//   cd tests/web && npm ci && FOUNTAIN_BIN=../../target/debug/fountain node --test web.test.mjs
//
// FOUNTAIN_WEB_SHOTS=DIR also saves the two README screenshots (particles, surface) there.

import { test, after } from "node:test";
import assert from "node:assert/strict";
import { spawn, execFileSync } from "node:child_process";
import fs from "node:fs";
import os from "node:os";
import path from "node:path";
import { fileURLToPath } from "node:url";
import { chromium } from "playwright-core";

const ROOT = path.resolve(path.dirname(fileURLToPath(import.meta.url)), "../..");
const BIN = process.env.FOUNTAIN_BIN ? path.resolve(process.env.FOUNTAIN_BIN) : path.join(ROOT, "target/debug/fountain");
const CHROMIUM = process.env.CHROMIUM || "/usr/bin/chromium";
const SCENE = "config/fountain_small.toml";
const TMP = fs.mkdtempSync(path.join(os.tmpdir(), "fountain-web-"));
// No ROS 2 and no iceoryx2: the page is the only way in.
const NODE_TOML = path.join(TMP, "node.toml");
fs.writeFileSync(NODE_TOML, "[ros2]\nenabled = false\n\n[iox2]\nenabled = false\n");
const SHOTS = process.env.FOUNTAIN_WEB_SHOTS;

const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
const running = new Set();

/** Starts `fountain ARGS` and waits for the URL its log prints. */
async function startNode(args, timeoutMs = 120000) {
  const child = spawn(BIN, args, {
    cwd: ROOT,
    env: { ...process.env, RUST_LOG: "warn,fountain=info" },
    stdio: ["ignore", "pipe", "pipe"],
  });
  const n = { child, log: "", url: null };
  running.add(n);
  n.exited = new Promise((r) => child.on("exit", (code, sig) => r({ code, sig })));
  n.url = await new Promise((resolve, reject) => {
    const t = setTimeout(() => reject(new Error(`no URL in the log after ${timeoutMs} ms:\n${n.log}`)), timeoutMs);
    const take = (d) => {
      n.log += d;
      const m = /web view at (http:\/\/\S+)/.exec(n.log);
      if (m) { clearTimeout(t); resolve(m[1]); }
    };
    child.stdout.on("data", take);
    child.stderr.on("data", take);
    n.exited.then(({ code, sig }) => { clearTimeout(t); reject(new Error(`fountain exited (${code ?? sig}) before serving:\n${n.log}`)); });
  });
  assert.match(n.url, /^http:\/\/127\.0\.0\.1:\d+\/$/);
  return n;
}

/** SIGTERM, then SIGKILL after 10 s. */
async function stopNode(n) {
  if (!n) return;
  running.delete(n);
  if (n.child.exitCode === null && n.child.signalCode === null) {
    n.child.kill("SIGTERM");
    const done = await Promise.race([n.exited, sleep(10000).then(() => null)]);
    if (!done) { n.child.kill("SIGKILL"); await n.exited; }
  }
  return n.exited;
}

after(async () => {
  for (const n of [...running]) await stopNode(n);
  fs.rmSync(TMP, { recursive: true, force: true });
});

async function browser(extraArgs = []) {
  return chromium.launch({
    executablePath: CHROMIUM,
    headless: true,
    args: [
      "--no-sandbox",
      "--use-angle=swiftshader",
      "--enable-unsafe-swiftshader",
      "--ignore-gpu-blocklist",
      ...extraArgs,
    ],
  });
}

/** Opens the page and waits for `frames` frames. */
async function open(b, url, frames = 3) {
  const page = await b.newPage({ viewport: { width: 960, height: 600 } });
  const errors = [];
  page.on("pageerror", (e) => errors.push(String(e)));
  page.on("console", (m) => { if (m.type() === "error") errors.push(m.text()); });
  await page.goto(url);
  await page.waitForFunction((n) => window.fountain && window.fountain.frames >= n, frames, { timeout: 60000 });
  page.errors = errors;
  return page;
}

const diag = (page) => page.evaluate(() => window.fountain.diag);

/** Waits until `pred(diag)` holds, polling the page's own diagnostics stream. A headless
 * chromium drawing in software on a 2-core machine beside the node answers a control a
 * few seconds late, and up to 25 s late has been seen (the input reaching the node that
 * late, in its log), so the wait is generous: a lost input still fails. */
async function until(page, pred, what, ms = 60000) {
  const end = Date.now() + ms;
  let d;
  while (Date.now() < end) {
    d = await diag(page);
    if (d && pred(d)) return d;
    await sleep(50);
  }
  assert.fail(`${what}: last diagnostics ${JSON.stringify(d)}`);
}

/** Pixel statistics of what the WebGL canvas shows: the share of strongly coloured pixels
 * (particles; the background, the basin and the floor are grey), of warm ones among them
 * (red, yellow or green over blue: half of the rainbow, none of the water, whose shading
 * keeps blue ≥ green ≥ red at any thickness; only the faucet's thin orange ring is warm in
 * both looks) and of non-background. */
async function pixels(page) {
  await page.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
  return page.evaluate(() => {
    const c = document.getElementById("view");
    const o = document.createElement("canvas");
    o.width = c.width; o.height = c.height;
    const g = o.getContext("2d");
    g.drawImage(c, 0, 0);
    const d = g.getImageData(0, 0, o.width, o.height).data;
    let coloured = 0, warm = 0, lit = 0;
    for (let i = 0; i < d.length; i += 4) {
      const r = d[i], gg = d[i + 1], b = d[i + 2];
      if (Math.max(r, gg, b) - Math.min(r, gg, b) > 60) {
        coloured++;
        if (Math.max(r, gg) > b + 40) warm++;
      }
      if (Math.abs(r - 13) + Math.abs(gg - 17) + Math.abs(b - 23) > 30) lit++;
    }
    const n = d.length / 4;
    return { coloured: coloured / n, warm: warm / n, lit: lit / n, width: o.width, height: o.height };
  });
}

test("web: the canvas shows the particles, and the surface look draws water", async (t) => {
  const n = await startNode(["run", "--scene", SCENE, "--node-config", NODE_TOML, "--web", "127.0.0.1:0"]);
  const b = await browser();
  try {
    const page = await open(b, n.url, 10);
    const hello = await page.evaluate(() => window.fountain.hello);
    assert.equal(hello.mode, "live");
    assert.equal(hello.scene, "fountain_small");
    const d = await until(page, (d) => d.particles > 0, "diagnostics");
    const frame = await page.evaluate(() => ({ count: window.fountain.frames, n: window.fountain.diag.particles }));
    assert.ok(frame.count >= 10);
    const p = await pixels(page);
    // The 1,600-particle pool fills a good part of the view; a blank page has none.
    assert.ok(p.coloured > 0.02, `only ${(100 * p.coloured).toFixed(2)} % coloured pixels: ${JSON.stringify(p)}`);
    if (SHOTS) await page.screenshot({ path: path.join(SHOTS, "web_particles.png") });
    assert.equal(await page.evaluate(() => window.fountain.surfaceOk), true, "no float render targets");
    await page.getByRole("radio", { name: "Surface" }).check();
    await sleep(500);
    const s = await pixels(page);
    // Water: blue, lit, not the rainbow. (Not "fewer coloured pixels": water of middling
    // thickness is a saturated blue, and a pool seen at the right moment has as many
    // saturated pixels as its rainbow particles; that once failed CI.)
    t.diagnostic(`pixels: ${JSON.stringify({ p, s })}`);
    assert.ok(p.warm > 0.01, `the particles show no rainbow: ${JSON.stringify(p)}`);
    assert.ok(s.lit > 0.05, `the surface draws nothing: ${JSON.stringify(s)}`);
    assert.ok(s.warm < p.warm / 4, `the surface still shows the rainbow: ${JSON.stringify({ p, s })}`);
    if (SHOTS) await page.screenshot({ path: path.join(SHOTS, "web_surface.png") });
    assert.deepEqual(page.errors, []);
    assert.ok(d.rtf > 0);
  } finally {
    await b.close();
    await stopNode(n);
  }
});

test("web: Pause stops the simulation clock, Step advances exactly one step, Resume restarts it", async () => {
  const n = await startNode(["run", "--scene", SCENE, "--node-config", NODE_TOML, "--web", "127.0.0.1:0"]);
  const b = await browser();
  try {
    const page = await open(b, n.url);
    await until(page, (d) => d.steps > 5 && !d.paused, "running");
    await page.getByRole("button", { name: "Pause" }).click();
    const p = await until(page, (d) => d.paused, "paused");
    await sleep(1500);
    const q = await diag(page);
    assert.equal(q.steps, p.steps, "steps while paused");
    assert.equal(q.time, p.time, "simulated time while paused");
    await page.getByRole("button", { name: "Step" }).click();
    const s = await until(page, (d) => d.steps !== p.steps, "one step");
    assert.equal(s.steps, p.steps + 1);
    await sleep(1500);
    const s2 = await diag(page);
    assert.equal(s2.steps, p.steps + 1, "Step took more than one step");
    assert.ok(s2.time > p.time);
    assert.equal(s2.paused, true);
    await page.getByRole("button", { name: "Resume" }).click();
    await until(page, (d) => !d.paused && d.steps > p.steps + 10, "resumed");
    assert.deepEqual(page.errors, []);
  } finally {
    await b.close();
    await stopNode(n);
  }
});

test("web: the Pump slider and the iterations control drive the node; garbage is refused and counted", async () => {
  const rec = path.join(TMP, "pump.mcap");
  const n = await startNode(["run", "--scene", SCENE, "--node-config", NODE_TOML, "--web", "127.0.0.1:0", "--record", rec]);
  const b = await browser();
  try {
    const page = await open(b, n.url);
    const d0 = await until(page, (d) => d.steps > 2, "running");
    assert.equal(d0.pump_mode, "music");
    // As a person drags it: the value moves and the page sends what the slider says.
    await page.evaluate(() => {
      const s = document.getElementById("pump");
      s.value = "3.3";
      s.dispatchEvent(new Event("input", { bubbles: true }));
    });
    const d = await until(page, (d) => Math.abs(d.pump - 3.3) < 1e-4, "pump_speed 3.3");
    assert.equal(d.pump_mode, "manual");
    assert.equal(await page.getByRole("radio", { name: "Manual" }).isChecked(), true);
    const iterations = page.getByRole("spinbutton", { name: "Solver iterations" });
    await iterations.fill("3");
    await iterations.blur();
    await until(page, (d) => d.iterations === 3, "3 iterations");
    // Out of range, through the page's own control: refused by the node, counted.
    const before = (await diag(page)).rejected;
    await iterations.fill("0");
    await iterations.blur();
    await page.evaluate(() => { ws.send("not json"); ws.send(JSON.stringify({ op: "pump", mode: 1, speed: -1, jitter: 0 })); });
    await until(page, (d) => d.rejected >= before + 3, "three rejections");
    const reasons = await page.evaluate(() => window.fountain.rejected);
    assert.ok(reasons.some((r) => r.startsWith("web/iterations")), JSON.stringify(reasons));
    assert.ok(reasons.some((r) => r.startsWith("web: malformed")), JSON.stringify(reasons));
    assert.ok(Math.abs((await diag(page)).pump - 3.3) < 1e-4, "a refused pump command changed the pump");
    await page.getByRole("radio", { name: "Music" }).check();
    await until(page, (d) => d.pump_mode === "music", "music mode");
  } finally {
    await b.close();
    await stopNode(n);
  }
  // The recording holds the page's inputs as the node applied them.
  const info = execFileSync(BIN, ["info", rec], { cwd: ROOT }).toString();
  assert.match(info, /inputs/);
});

test("web: a fake microphone playing a tone moves the pump as `fountain notes audio` would", async () => {
  const wav = path.join(TMP, "tone.wav");
  execFileSync("sox", ["-n", "-r", "16000", "-c", "1", "-b", "16", wav, "synth", "4", "sine", "440", "vol", "0.5"]);
  // What `fountain notes audio` makes of the tone.
  const cli = execFileSync(BIN, ["notes", "audio", wav, "--dry-run"], { cwd: ROOT }).toString()
    .trim().split("\n").map((l) => JSON.parse(l)).filter((x) => x.pitch >= 0);
  const median = (xs) => { const s = [...xs].sort((a, b) => a - b); return s[Math.floor(s.length / 2)]; };
  const cliPitch = median(cli.map((x) => x.pitch));
  const cliLoud = median(cli.map((x) => x.loudness));
  // The scene's music mapping (config/fountain_small.toml: the defaults): pitches 48..84
  // map to 4..14 m/s, loudness does not scale.
  const expected = 4 + (Math.min(84, Math.max(48, cliPitch)) - 48) / 36 * 10;
  const n = await startNode(["run", "--scene", SCENE, "--node-config", NODE_TOML, "--web", "127.0.0.1:0"]);
  const b = await browser([
    "--use-fake-ui-for-media-stream",
    "--use-fake-device-for-media-stream",
    `--use-file-for-fake-audio-capture=${wav}`,
    "--autoplay-policy=no-user-gesture-required",
  ]);
  try {
    const page = await open(b, n.url);
    await until(page, (d) => d.steps > 2, "running");
    await page.getByRole("button", { name: "Listen" }).click();
    await page.waitForFunction(() => window.fountain.notesSent.filter((x) => x.pitch >= 0).length >= 50, null, { timeout: 30000 });
    const notes = await page.evaluate(() => window.fountain.notesSent.filter((x) => x.pitch >= 0));
    const pagePitch = median(notes.map((x) => x.pitch));
    assert.ok(Math.abs(pagePitch - cliPitch) < 0.5, `page pitch ${pagePitch}, notes audio ${cliPitch}`);
    assert.ok(Math.abs(median(notes.map((x) => x.loudness)) - cliLoud) < 0.15, "loudness");
    // The notes travel the socket as any control does, so they get `until`'s whole wait.
    // (30 s failed once on 2026-12-18, the pump still at the scene's 6 m/s: the page was
    // reading diagnostics 14 s old from the sockets' buffers, which its acks now bound;
    // see the end of this test.) A failure says what the page was sending then, and
    // which notes the node applied last (it logs every input it applies, with the
    // simulation time).
    const lastNotes = () => page.evaluate(() => JSON.stringify(window.fountain.notesSent.slice(-5)));
    await until(page, (d) => d.pump_mode === "music" && Math.abs(d.pump - expected) < 0.05 * expected,
      `pump near ${expected.toFixed(2)} m/s`).catch(async (e) => {
      const applied = n.log.split("\n").filter((l) => / note /.test(l)).slice(-3).join(" | ");
      e.message += `; the page's last notes ${await lastNotes()}, listening ${await page.evaluate(() => window.fountain.listening)}`
        + `; the node's last notes: ${applied || "none"}; its log ends: ${n.log.split("\n").slice(-6).join(" | ")}`;
      throw e;
    });
    // And it stays there while the tone sounds: the median of 2 s of frames.
    const pumps = [];
    for (let i = 0; i < 20; i++) { pumps.push((await diag(page)).pump); await sleep(100); }
    assert.ok(Math.abs(median(pumps) - expected) < 0.05 * expected, `pump ${JSON.stringify(pumps)}, expected ${expected}`);
    const d = await diag(page);
    assert.ok(d.rejected === 0, `notes refused: ${JSON.stringify(await page.evaluate(() => window.fountain.rejected))}`);
    // The page shows the node's present, not its past, though its main thread is busy
    // tracking the pitch: its diagnostics are close to the last note the node applied
    // (the node logs each with the simulation time). Before the page acknowledged what
    // it handled, the sockets' buffers held 14 s of messages here.
    const times = [...n.log.matchAll(/ note .* at t = ([0-9.]+) s/g)].map((m) => Number(m[1]));
    assert.ok(times.length > 0, "no note in the node's log");
    const behind = times[times.length - 1] - d.time;
    assert.ok(behind < 2, `the page's diagnostics (t = ${d.time}) are ${behind.toFixed(2)} s behind the node's last note`);
  } finally {
    await b.close();
    await stopNode(n);
  }
});

test("web: a replayed recording is shown (and takes no inputs)", async () => {
  const rec = path.join(TMP, "replay.mcap");
  execFileSync(BIN, ["simulate", "--scene", SCENE, "--steps", "90", "-o", rec, "--points-rate", "30", "-q"], { cwd: ROOT });
  const n = await startNode(["replay", rec, "--node-config", NODE_TOML, "--no-iox2", "--web", "127.0.0.1:0", "--loop", "-q"]);
  const b = await browser();
  try {
    const page = await open(b, n.url, 5);
    const hello = await page.evaluate(() => window.fountain.hello);
    assert.equal(hello.mode, "replay");
    assert.equal(hello.scene, "fountain_small");
    assert.equal(await page.getByRole("button", { name: "Pause" }).isDisabled(), true);
    await until(page, (d) => d.particles === 1600, "recorded diagnostics");
    const p = await pixels(page);
    assert.ok(p.coloured > 0.02, JSON.stringify(p));
    assert.deepEqual(page.errors, []);
  } finally {
    await b.close();
    await stopNode(n);
  }
});
