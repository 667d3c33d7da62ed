// Times ONNX Runtime's CPU provider on the benchmark's PV-LSTM (the ONNX files of
// tools/bench_onnx.py), one thread, for scripts/bench.sh; JSON in bench_torch.py's
// `run` layout, so that tools/bench_report.py reads both alike.
//
//   node tools/bench_onnxruntime.mjs --data DIR --ort DIR [--quick] [-o out.json]
//
// --ort: the directory holding node_modules/onnxruntime-node. Before timing, each case's
// boxes (and crossing probabilities) must match PyTorch float64 (reference.safetensors)
// and the weights file's self-test within bench_torch.py's bounds, the float ones for
// the float models and its INT8_* sanity bounds for the int8 ones (_i8.onnx, pvlstm/i8/...).
import fs from 'node:fs';
import path from 'node:path';
import { createRequire } from 'node:module';

const args = process.argv.slice(2);
const opt = (name) => (args.includes(name) ? args[args.indexOf(name) + 1] : undefined);
const [data, ortDir, output, quick] = [opt('--data'), opt('--ort'), opt('-o'), args.includes('--quick')];
const fail = (message) => {
  console.error(message);
  process.exit(message.startsWith('usage') ? 2 : 1);
};
if (!data || !ortDir) {
  fail('usage: node tools/bench_onnxruntime.mjs --data DIR --ort DIR [--quick] [-o out.json]');
}
const require = createRequire(path.join(path.resolve(ortDir), 'package.json'));
const ort = require('onnxruntime-node');
const ortVersion = require('onnxruntime-node/package.json').version;

// safetensors: an 8-byte little-endian header length, a JSON header, the raw data.
function readSafetensors(file) {
  const b = fs.readFileSync(file);
  const n = Number(b.readBigUInt64LE(0));
  const header = JSON.parse(b.subarray(8, 8 + n).toString('utf8'));
  const get = (name) => {
    const e = header[name];
    if (!e) throw new Error(`${file}: no tensor '${name}'`);
    const raw = b.subarray(8 + n + e.data_offsets[0], 8 + n + e.data_offsets[1]);
    const copy = raw.buffer.slice(raw.byteOffset, raw.byteOffset + raw.length);
    if (e.dtype === 'F32') return new Float32Array(copy);
    if (e.dtype === 'F64') return new Float64Array(copy);
    throw new Error(`${file}: tensor '${name}' is ${e.dtype}`);
  };
  return { metadata: header.__metadata__ || {}, get };
}

// bench_torch.py's SHAPES (dim: the box dimension; 2D boxes are in pixels) and bounds:
// float32 per predicted step and on the self-test, then the int8 ones over the horizon.
const SHAPES = [
  { name: 'o4p4_attr', observe: 4, horizon: 4, attribute: true, crossing: false, dim: 6 },
  { name: 'o15p60', observe: 15, horizon: 60, attribute: false, crossing: false, dim: 6 },
  { name: 'o16p16_cross', observe: 16, horizon: 16, attribute: false, crossing: true, dim: 4 },
];
const BATCHES = [1, 8, 32, 64, 256];
const HIDDEN = 512;
const [SELFTEST_TOLERANCE, REFERENCE_TOLERANCE_PER_STEP] = [1e-4, 1e-4];
const [SELFTEST_TOLERANCE_2D, REFERENCE_TOLERANCE_PER_STEP_2D, CROSSING_TOLERANCE] = [1e-2, 1e-2, 1e-4];
const [INT8_BOX_TOLERANCE, INT8_BOX_TOLERANCE_2D, INT8_CROSSING_TOLERANCE] = [0.1, 0.5, 0.05];
// The float model, then its int8 copy (tools/bench_onnx.py's _i8 files).
const VARIANTS = [{ dtype: 'f32', suffix: '' }, { dtype: 'i8', suffix: '_i8' }];

const inputs = readSafetensors(path.join(data, 'inputs.safetensors'));
const reference = readSafetensors(path.join(data, 'reference.safetensors'));
const options = { intraOpNumThreads: 1, interOpNumThreads: 1, executionMode: 'sequential', graphOptimizationLevel: 'all' };

const maxAbs = (a, b, n = a.length) => {
  let e = 0;
  for (let i = 0; i < n; ++i) e = Math.max(e, Math.abs(a[i] - b[i]));
  return e;
};
const median = (xs) => {
  const s = [...xs].sort((x, y) => x - y);
  return s.length % 2 ? s[(s.length - 1) / 2] : (s[s.length / 2 - 1] + s[s.length / 2]) / 2;
};
const now = () => Number(process.hrtime.bigint()) / 1e9;
const feed = (values, dims) => ({ observed: new ort.Tensor('float32', Float32Array.from(values), dims) });

// bench_torch.py's time_call: a warm-up, then samples of enough calls for sampleS each.
async function timeCall(fn, warmupS, sampleS, samples, budgetS) {
  let t0 = now();
  await fn();
  const first = now() - t0;
  const warmEnd = now() + warmupS;
  while (now() < warmEnd) await fn();
  const calls = Math.max(1, Math.floor(sampleS / Math.max(first, 1e-7)));
  const times = [];
  const end = now() + budgetS;
  while (times.length < samples && (times.length < 3 || now() < end)) {
    t0 = now();
    for (let i = 0; i < calls; ++i) await fn();
    times.push((now() - t0) / calls);
  }
  return { med: median(times), best: Math.min(...times), n: times.length, calls };
}

const [warmupS, sampleS, samples, budgetS] = quick ? [0.05, 0.01, 5, 0.5] : [0.3, 0.05, 15, 4.0];
const results = [];
let selftestError = null;
let selftestError2d = null;
for (const s of SHAPES) for (const v of VARIANTS) {
  const int8 = v.dtype === 'i8';
  const file = path.join(data, `onnx_h${HIDDEN}_${s.name}${v.suffix}.onnx`);
  if ((s.crossing || int8) && !fs.existsSync(file)) {
    console.error(`${file}: not exported, not timed`);
    continue;
  }
  const session = await ort.InferenceSession.create(file, options);
  // The weights file's self-test (observe 4 / predict 4 in 3D), with float32's bounds:
  // the int8 copy is held to float64 below only. The 2D file is read only when its shape
  // is timed, so that a data directory without it still runs the 3D shapes.
  const weights = `pvlstm${s.crossing ? '2d' : ''}_h${HIDDEN}.safetensors`;
  const selftest = int8 || s.name === 'o15p60' ? null
    : readSafetensors(path.join(data, weights)).metadata.selftest;
  if (selftest) {
    const test = JSON.parse(selftest);
    const out = await session.run(feed(test.observed.flat(2), [test.observed.length, s.observe, s.dim]));
    const error = maxAbs(out.boxes.data, test.predicted.flat(2));
    const crossingError = s.crossing ? maxAbs(out.crossing.data, test.crossing.flat(2)) : 0;
    const bound = s.crossing ? SELFTEST_TOLERANCE_2D : SELFTEST_TOLERANCE;
    if (!(error < bound) || !(crossingError < CROSSING_TOLERANCE)) {
      fail(`${file}: boxes differ from the weights file's self-test by ${error} (bound ${bound}), crossing ` +
           `probabilities by ${crossingError} (bound ${CROSSING_TOLERANCE})`);
    }
    if (s.crossing) selftestError2d = error;
    else selftestError = error;
  }
  const all = inputs.get(`observed${s.crossing ? '2d' : ''}_o${s.observe}`);
  const want = reference.get(`boxes_h${HIDDEN}_${s.name}`);
  const wantCrossing = s.crossing ? reference.get(`crossing_h${HIDDEN}_${s.name}`) : null;
  const perStep = s.crossing ? REFERENCE_TOLERANCE_PER_STEP_2D : REFERENCE_TOLERANCE_PER_STEP;
  const boxBound = int8 ? (s.crossing ? INT8_BOX_TOLERANCE_2D : INT8_BOX_TOLERANCE) : perStep * s.horizon;
  const crossingBound = int8 ? INT8_CROSSING_TOLERANCE : CROSSING_TOLERANCE;
  for (const batch of BATCHES) {
    const feeds = feed(all.subarray(0, batch * s.observe * s.dim), [batch, s.observe, s.dim]);
    const out = await session.run(feeds);
    const error = maxAbs(out.boxes.data, want, batch * s.horizon * s.dim);
    const name = `pvlstm/${v.dtype}/H${HIDDEN}/${s.name}/batch:${batch}`;
    if (!(error < boxBound)) {
      fail(`${name}: boxes differ from PyTorch float64's by ${error} (> ${boxBound} over ${s.horizon} ` +
           'steps); not timing it');
    }
    const crossingError = s.crossing ? maxAbs(out.crossing.data, wantCrossing, batch * s.horizon * 2) : null;
    if (s.crossing && !(crossingError < crossingBound)) {
      fail(`${name}: crossing probabilities differ from PyTorch float64's by ${crossingError} ` +
           `(> ${crossingBound}); not timing it`);
    }
    const t = await timeCall(() => session.run(feeds), warmupS, sampleS, samples, budgetS);
    const steps = (s.observe - 1) + s.observe + s.horizon * (s.attribute || s.crossing ? 2 : 1);
    const flops = steps * 2 * 4 * HIDDEN * (s.dim + HIDDEN);
    const row = { name, dtype: v.dtype, hidden: HIDDEN, shape: s.name, observe: s.observe, horizon: s.horizon,
                  attribute: s.attribute, batch, threads: 1, median_s: t.med, min_s: t.best, samples: t.n,
                  calls_per_sample: t.calls, us_per_ped: 1e6 * t.med / batch, gflops: flops * batch / t.med * 1e-9,
                  max_abs_error: error };
    if (s.crossing) Object.assign(row, { crossing: true, crossing_max_abs_error: crossingError });
    results.push(row);
    console.error(`${name}  onnxruntime  ${(1e6 * t.med / batch).toFixed(1).padStart(10)} us/ped`);
  }
}
const report = { implementation: 'onnxruntime', onnxruntime_version: ortVersion, node_version: process.version,
                 session_options: options, selftest_max_abs_error: selftestError,
                 selftest_max_abs_error_2d_px: selftestError2d, threads: 1, quick, results };
const text = JSON.stringify(report, null, 2) + '\n';
if (output) fs.writeFileSync(output, text);
else process.stdout.write(text);
