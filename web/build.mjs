#!/usr/bin/env node
// Builds the try-on page: node web/build.mjs --out DIR [--sourcemap]
//
// 1. Generates a static protobuf.js module (ES module, encode/decode only) from
//    proto/vton/v1/tryon.proto with pbjs, in memory.
// 2. Bundles src/main.js -> app.js and src/worker.js -> worker.js (esbuild: ES2020,
//    minified, tree-shaken, IIFE) and src/app.css -> app.css; copies src/index.html.
// 3. Writes a gzip (level 9) sibling of each file, for servers that send
//    Content-Encoding: gzip, and prints raw and gzipped sizes.
// Works offline once `npm ci` has installed node_modules.
import fs from 'node:fs';
import { createRequire } from 'node:module';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import zlib from 'node:zlib';

const here = path.dirname(fileURLToPath(import.meta.url));
const require = createRequire(import.meta.url);

function usage(message) {
  if (message) console.error(`build.mjs: ${message}`);
  console.error('usage: node web/build.mjs --out DIR [--sourcemap]');
  process.exit(2);
}

const args = process.argv.slice(2);
let out = null;
let sourcemap = false;
for (let i = 0; i < args.length; i++) {
  const a = args[i];
  if (a === '--out') out = args[++i];
  else if (a.startsWith('--out=')) out = a.slice(6);
  else if (a === '--sourcemap') sourcemap = true;
  else if (a === '-h' || a === '--help') usage();
  else usage(`unknown argument '${a}'`);
}
if (!out) usage('--out DIR is required');
out = path.resolve(process.cwd(), out);

let esbuild;
try {
  esbuild = await import('esbuild');
} catch (e) {
  console.error(`build.mjs: esbuild is not installed (run 'npm ci' in ${here}): ${e.message}`);
  process.exit(1);
}
const pkg = JSON.parse(fs.readFileSync(path.join(here, 'package.json'), 'utf8'));
const protoFile = path.resolve(here, '../proto/vton/v1/tryon.proto');

// ------------------------------------------------------------------ protobuf module
function generateProto() {
  const { pbjs } = require('protobufjs-cli');
  const pbjsArgs = ['-t', 'static-module', '-w', 'es6', '--no-create', '--no-verify', '--no-convert', '--no-delimited', '--no-typeurl', '--no-service', '--no-comments', protoFile];
  return new Promise((resolve, reject) => pbjs.main(pbjsArgs, (err, output) => (err ? reject(err) : resolve(output))));
}
let protoSource;
try {
  protoSource = await generateProto();
} catch (e) {
  console.error(`build.mjs: pbjs failed on ${protoFile}: ${e.message}`);
  process.exit(1);
}

const plugins = [
  {
    name: 'vton',
    setup(build) {
      build.onResolve({ filter: /^vton-proto$/ }, () => ({ path: protoFile, namespace: 'vton-proto' }));
      build.onLoad({ filter: /.*/, namespace: 'vton-proto' }, () => ({ contents: protoSource, loader: 'js', resolveDir: here }));
      // protobuf.js looks for long.js for 64-bit integers; without it they are JS numbers,
      // which is exact below 2^53 (sequence numbers, microsecond times). Leave it out.
      build.onResolve({ filter: /^long$/ }, () => ({ path: 'long', namespace: 'vton-empty' }));
      build.onLoad({ filter: /.*/, namespace: 'vton-empty' }, () => ({ contents: 'module.exports = null;', loader: 'js' }));
    },
  },
];

// ------------------------------------------------------------------ bundles
fs.mkdirSync(out, { recursive: true });
const common = {
  absWorkingDir: here,
  bundle: true,
  minify: true,
  treeShaking: true,
  target: 'es2020',
  platform: 'browser',
  format: 'iife',
  legalComments: 'eof',
  sourcemap: sourcemap ? 'linked' : false,
  outdir: out,
  entryNames: '[name]',
  metafile: true,
  logLevel: 'warning',
  write: true,
};
let js, css;
try {
  const app = await esbuild.build({ ...common, entryPoints: { app: 'src/main.js' }, define: { __VERSION__: JSON.stringify(pkg.version) }, plugins });
  // protobuf.js has no licence comment of its own for esbuild to keep: add its notice.
  const pb = JSON.parse(fs.readFileSync(path.join(here, 'node_modules/protobufjs/package.json'), 'utf8'));
  const banner = `/*! protobuf.js ${pb.version} | Copyright (c) 2016, Daniel Wirtz | ${pb.license} | https://github.com/protobufjs/protobuf.js */`;
  const worker = await esbuild.build({ ...common, entryPoints: { worker: 'src/worker.js' }, banner: { js: banner }, plugins });
  js = { metafile: { inputs: { ...app.metafile.inputs, ...worker.metafile.inputs } } };
  css = await esbuild.build({ ...common, entryPoints: { app: 'src/app.css' }, loader: { '.css': 'css' } });
} catch (e) {
  console.error(`build.mjs: esbuild failed: ${e.message}`);
  process.exit(1);
}
const html = fs
  .readFileSync(path.join(here, 'src/index.html'), 'utf8')
  .replace(/>\s*\n\s*</g, '><')
  .trim();
fs.writeFileSync(path.join(out, 'index.html'), html + '\n');

// ------------------------------------------------------------------ gzip and report
const files = ['index.html', 'app.js', 'worker.js', 'app.css'];
let gzJs = 0, rawJs = 0;
const fmt = (n) => n.toLocaleString('en-US').padStart(9);
for (const f of files) {
  const raw = fs.readFileSync(path.join(out, f));
  const gz = zlib.gzipSync(raw, { level: 9 });
  fs.writeFileSync(path.join(out, f + '.gz'), gz);
  if (f.endsWith('.js')) {
    gzJs += gz.length;
    rawJs += raw.length;
  }
  console.log(`${f.padEnd(11)} ${fmt(raw.length)} B   gzip ${fmt(gz.length)} B`);
}
console.log(`total JS    ${fmt(rawJs)} B   gzip ${fmt(gzJs)} B (${(gzJs / 1024).toFixed(1)} KiB gzipped JavaScript)`);

// The npm packages that ended up in the bundles (THIRD_PARTY.md must list them).
const bundled = new Set();
for (const input of Object.keys({ ...js.metafile.inputs, ...css.metafile.inputs })) {
  const m = /node_modules\/((?:@[^/]+\/)?[^/]+)\//.exec(input);
  if (m) bundled.add(m[1]);
}
const versions = [...bundled].sort().map((name) => {
  const p = JSON.parse(fs.readFileSync(path.join(here, 'node_modules', name, 'package.json'), 'utf8'));
  return `${name}@${p.version} (${p.license})`;
});
console.log(`bundled npm packages: ${versions.join(', ')}`);
