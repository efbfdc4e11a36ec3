// The browser preview in a real headless Chromium (Debian's chromium, driven
// by playwright-core from web/node_modules):
//   node tests/client/preview_browser_test.mjs --bin-dir=build/bin
// starts persona-server, streams a generated utterance through persona-client,
// writes `persona-client preview` of it, opens the page from disk, plays it,
// and checks from two screenshots a second apart that the skeleton is drawn
// and moves, that the page's clock follows the audio, and that the page
// logged no errors. Then the live preview: `persona-client stream
// --preview_port` serves the page and relays the session's frames over a
// WebSocket. And three.js's own GLTFLoader reads the client's .glb export.
// Exit 77 (skipped) where chromium or playwright-core is missing.
import { spawn, spawnSync } from "node:child_process";
import fs from "node:fs";
import os from "node:os";
import path from "node:path";
import { fileURLToPath } from "node:url";
import zlib from "node:zlib";

const here = path.dirname(fileURLToPath(import.meta.url));
const root = path.resolve(here, "../..");
const binDir = path.resolve(process.argv.find((a) => a.startsWith("--bin-dir="))?.slice(10) ?? "build/bin");
const chromiumPath = process.env.PERSONA_CHROMIUM ?? "/usr/bin/chromium";

function skip(why) {
  console.error(`skipped: ${why}`);
  process.exit(77);
}
if (!fs.existsSync(chromiumPath)) skip(`${chromiumPath} not found (Debian package chromium)`);
let chromium;
try {
  ({ chromium } = await import(path.join(root, "web/node_modules/playwright-core/index.mjs")));
} catch (error) {
  skip(`playwright-core is not installed (scripts/install_web_deps.sh): ${error.message}`);
}

let failures = 0;
function check(condition, what) {
  console.error(`${condition ? "ok  " : "FAIL"} ${what}`);
  if (!condition) failures += 1;
}

// A speech-like tone (190 Hz, 3 Hz syllables) as 16 kHz PCM16 WAV.
function writeWav(file, seconds) {
  const rate = 16000, n = Math.round(seconds * rate);
  const data = Buffer.alloc(44 + 2 * n);
  data.write("RIFF", 0); data.writeUInt32LE(36 + 2 * n, 4); data.write("WAVEfmt ", 8);
  data.writeUInt32LE(16, 16); data.writeUInt16LE(1, 20); data.writeUInt16LE(1, 22);
  data.writeUInt32LE(rate, 24); data.writeUInt32LE(2 * rate, 28); data.writeUInt16LE(2, 32);
  data.writeUInt16LE(16, 34); data.write("data", 36); data.writeUInt32LE(2 * n, 40);
  for (let i = 0; i < n; ++i) {
    const t = i / rate;
    const v = 0.25 * (0.5 + 0.5 * Math.sin(2 * Math.PI * 3 * t)) * Math.sin(2 * Math.PI * 190 * t);
    data.writeInt16LE(Math.round(v * 32767), 44 + 2 * i);
  }
  fs.writeFileSync(file, data);
}

// RGBA pixels of an 8-bit, non-interlaced PNG (what Chromium's screenshots are).
function decodePng(buffer) {
  let offset = 8, width = 0, height = 0, colorType = 0;
  const idat = [];
  while (offset < buffer.length) {
    const length = buffer.readUInt32BE(offset), type = buffer.toString("ascii", offset + 4, offset + 8);
    const body = buffer.subarray(offset + 8, offset + 8 + length);
    if (type === "IHDR") {
      width = body.readUInt32BE(0); height = body.readUInt32BE(4); colorType = body[9];
      if (body[8] !== 8 || body[12] !== 0) throw new Error("only 8-bit non-interlaced PNGs");
    } else if (type === "IDAT") {
      idat.push(body);
    }
    offset += 12 + length;
  }
  const channels = colorType === 6 ? 4 : colorType === 2 ? 3 : 0;
  if (!channels) throw new Error(`PNG colour type ${colorType}`);
  const raw = zlib.inflateSync(Buffer.concat(idat));
  const stride = width * channels, pixels = Buffer.alloc(width * height * 4);
  let previous = Buffer.alloc(stride);
  for (let y = 0; y < height; ++y) {
    const filter = raw[y * (stride + 1)];
    const line = Buffer.from(raw.subarray(y * (stride + 1) + 1, (y + 1) * (stride + 1)));
    for (let x = 0; x < stride; ++x) {
      const a = x >= channels ? line[x - channels] : 0, b = previous[x], c = x >= channels ? previous[x - channels] : 0;
      const p = a + b - c, pa = Math.abs(p - a), pb = Math.abs(p - b), pc = Math.abs(p - c);
      const predictor = [0, a, b, (a + b) >> 1, pa <= pb && pa <= pc ? a : pb <= pc ? b : c][filter];
      line[x] = (line[x] + predictor) & 0xff;
    }
    for (let x = 0; x < width; ++x) {
      for (let k = 0; k < 4; ++k) pixels[4 * (y * width + x) + k] = k < channels ? line[x * channels + k] : 255;
    }
    previous = line;
  }
  return { width, height, pixels };
}

// Bone pixels: the page draws bones orange (0xd9904a) and joints blue on a
// light grey background.
function isSkeleton(p, i) {
  const r = p[i], g = p[i + 1], b = p[i + 2];
  return (r > g + 40 && g > b + 10) || (b > r + 50 && b > g + 20);
}
function compare(a, b) {
  let skeletonA = 0, skeletonB = 0, movedOnSkeleton = 0;
  for (let i = 0; i < a.pixels.length; i += 4) {
    const sa = isSkeleton(a.pixels, i), sb = isSkeleton(b.pixels, i);
    skeletonA += sa; skeletonB += sb;
    const differs = Math.abs(a.pixels[i] - b.pixels[i]) + Math.abs(a.pixels[i + 1] - b.pixels[i + 1]) +
                    Math.abs(a.pixels[i + 2] - b.pixels[i + 2]) > 60;
    if (differs && (sa || sb)) movedOnSkeleton += 1;
  }
  return { skeletonA, skeletonB, movedOnSkeleton };
}

function startServer() {
  return new Promise((resolve, reject) => {
    const server = spawn(path.join(binDir, "persona-server"),
                         ["--port=0", "--metrics_port=-1", "--listen_address=127.0.0.1"],
                         { stdio: ["ignore", "ignore", "pipe"], env: { ...process.env, OMP_WAIT_POLICY: "PASSIVE" } });
    let log = "";
    const timer = setTimeout(() => reject(new Error(`persona-server did not start:\n${log}`)), 180000);
    server.stderr.on("data", (chunk) => {
      log += chunk;
      const found = /grpc_port=(\d+)/.exec(log);
      if (found) { clearTimeout(timer); resolve({ server, port: Number(found[1]) }); }
    });
    server.on("exit", (code) => reject(new Error(`persona-server exited ${code}:\n${log}`)));
  });
}

function client(args) {
  const run = spawnSync(path.join(binDir, "persona-client"), args, { encoding: "utf8", timeout: 300000 });
  if (run.status !== 0) throw new Error(`persona-client ${args.join(" ")} failed (${run.status}):\n${run.stderr}`);
  return run;
}

async function openPage(browser, url) {
  const page = await browser.newPage({ viewport: { width: 640, height: 480 } });
  const errors = [];
  page.on("console", (message) => { if (message.type() === "error") errors.push(message.text()); });
  page.on("pageerror", (error) => errors.push(String(error)));
  await page.goto(url);
  await page.waitForFunction(() => document.body.dataset.ready === "1" || document.body.dataset.errors, null,
                             { timeout: 30000 });
  return { page, errors };
}

const work = fs.mkdtempSync(path.join(process.env.TEST_TMPDIR ?? os.tmpdir(), "persona_preview_"));
const wav = path.join(work, "talk.wav");
writeWav(wav, 6.0);
const { server, port } = await startServer();
const browser = await chromium.launch({
  executablePath: chromiumPath,
  // Software WebGL (no GPU here); audio plays to no device.
  args: ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
         "--autoplay-policy=no-user-gesture-required"],
});
try {
  // ---- From files.
  client(["stream", `--server=127.0.0.1:${port}`, `--audio=${wav}`, `--out=${work}/talk.npz`, "--as_fast_as_possible"]);
  client(["preview", `--motion=${work}/talk.npz`, `--audio=${wav}`, `--out=${work}/preview`]);
  for (const file of ["index.html", "preview.js", "motion.js", "audio.wav", "contact_sheet.png"]) {
    check(fs.existsSync(path.join(work, "preview", file)), `preview folder has ${file}`);
  }
  const { page, errors } = await openPage(browser, `file://${work}/preview/index.html`);
  check(await page.evaluate(() => window.personaPreview?.frames()) === 180, "the page holds the 180 frames");
  await page.click("#play");
  await page.waitForTimeout(1500);
  const first = decodePng(await page.screenshot());
  const t1 = await page.evaluate(() => window.personaPreview.now());
  await page.waitForTimeout(1000);
  const second = decodePng(await page.screenshot());
  const t2 = await page.evaluate(() => window.personaPreview.now());
  const audioTime = await page.evaluate(() => document.getElementById("audio").currentTime);
  check(t2 - t1 > 0.5 && t2 - t1 < 1.6, `it plays: the clock went ${t1.toFixed(2)} -> ${t2.toFixed(2)} s in 1 s`);
  check(Math.abs(audioTime - t2) < 0.25, `the motion follows the audio clock (audio ${audioTime.toFixed(2)} s)`);
  const seen = compare(first, second);
  check(seen.skeletonA > 500 && seen.skeletonB > 500,
        `the skeleton is drawn (${seen.skeletonA} and ${seen.skeletonB} skeleton pixels)`);
  check(seen.movedOnSkeleton > 100, `the skeleton moves between the two screenshots (${seen.movedOnSkeleton} pixels)`);
  check(errors.length === 0, `no console errors${errors.length ? ": " + errors.join(" | ") : ""}`);
  fs.writeFileSync(path.join(work, "screenshot_a.png"), await page.screenshot());
  await page.close();

  // ---- The .glb export in three.js's GLTFLoader (what a web integrator uses).
  client(["generate", `--server=127.0.0.1:${port}`, `--audio=${wav}`, `--out=${work}/talk.glb`]);
  const { GLTFLoader } = await import(path.join(root, "web/node_modules/three/examples/jsm/loaders/GLTFLoader.js"));
  const glb = fs.readFileSync(path.join(work, "talk.glb"));
  const gltf = await new GLTFLoader().parseAsync(glb.buffer.slice(glb.byteOffset, glb.byteOffset + glb.byteLength), "");
  let skinnedMeshes = 0, bones = 0;
  gltf.scene.traverse((object) => { skinnedMeshes += object.isSkinnedMesh ? 1 : 0; bones += object.isBone ? 1 : 0; });
  const clip = gltf.animations[0];
  check(skinnedMeshes === 1 && bones === 55,
        `GLTFLoader finds the skinned mesh and 55 bones (${skinnedMeshes}, ${bones})`);
  check(gltf.animations.length === 1 && clip.tracks.length === 56 && Math.abs(clip.duration - 179 / 30) < 1e-3,
        `one animation: 55 rotation tracks and the root's path over ${clip?.duration?.toFixed(3)} s`);

  // ---- Live: persona-client serves the page and its own session's frames.
  const livePort = 20000 + Math.floor(Math.random() * 20000);
  const live = spawn(path.join(binDir, "persona-client"),
                     ["stream", `--server=127.0.0.1:${port}`, `--audio=${wav}`, `--out=${work}/live.npz`,
                      `--preview_port=${livePort}`, "--preview_linger_seconds=20", "--profile=low_latency"],
                     { stdio: ["ignore", "ignore", "pipe"] });
  let liveLog = "";
  live.stderr.on("data", (chunk) => { liveLog += chunk; });
  const deadline = Date.now() + 30000;
  while (!/preview at http/.test(liveLog) && Date.now() < deadline) await new Promise((r) => setTimeout(r, 100));
  check(/preview at http/.test(liveLog), "the live preview is announced");
  const viewer = await openPage(browser, `http://127.0.0.1:${livePort}/`);
  await viewer.page.waitForFunction(() => window.personaPreview.frames() > 0, null, { timeout: 30000 });
  await viewer.page.waitForTimeout(300);
  const liveA = decodePng(await viewer.page.screenshot());
  const framesA = await viewer.page.evaluate(() => window.personaPreview.frames());
  await viewer.page.waitForTimeout(1500);
  const liveB = decodePng(await viewer.page.screenshot());
  const framesB = await viewer.page.evaluate(() => window.personaPreview.frames());
  check(framesB > framesA && framesA > 0, `live frames arrive as the session streams (${framesA} -> ${framesB})`);
  const liveSeen = compare(liveA, liveB);
  check(liveSeen.skeletonA > 500 && liveSeen.movedOnSkeleton > 100,
        `the live skeleton is drawn and moves (${liveSeen.skeletonA} pixels, ${liveSeen.movedOnSkeleton} moved)`);
  const liveErrors = viewer.errors.join(" | ");
  check(viewer.errors.length === 0, `no console errors live${liveErrors ? ": " + liveErrors : ""}`);
  await viewer.page.close();
  live.kill("SIGINT");
} finally {
  await browser.close();
  server.kill("SIGTERM");
}
console.error(failures === 0 ? "all preview checks passed" : `${failures} preview checks failed`);
process.exit(failures === 0 ? 0 : 1);
