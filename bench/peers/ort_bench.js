// ONNX Runtime (npm onnxruntime-node, CPU execution provider) timings of the zoo models.
//
//   node bench/peers/ort_bench.js --dir build/bench/ort [--models rdae8,...]
//        [--variants fp32,qdq_s8] [--threads 1,2] [--reps 3] [--warmup 1]
//
// --dir holds what bench/peers/ort_prep.py writes: <model>.inputs.bin/.json (the
// benchmark frame), <model>.fp32.onnx and <model>.qdq_<act>.onnx.
//
// Each (model, variant, threads) gets its own session: graphOptimizationLevel 'all',
// intraOpNumThreads = threads, interOpNumThreads 1, sequential execution, profiling on.
// The input tensors are created once per model (they wrap the file's Float32Array).
// --spin 0 sets session.intra_op.allow_spinning = 0 (idle pool threads sleep instead of
// spinning; bench/run.sh's default on this shared machine, see docs/bench.md).
// Two times per run:
//   wall     session.run() as node sees it: ORT's kernels plus the binding's work
//            (wrapping inputs, allocating and copying the outputs into JS arrays)
//   kernels  the sum of the run's node events (cat "Node", "*_kernel_time") in ORT's
//            profile, i.e. ORT's kernels alone
// Error of each qdq variant vs fp32 (first threads count, the last run's color_out):
// PSNR after (x/(1+x))^(1/2.2) on max(x, 0) with peak 1, and relative L2.  The fp32
// color_out is also written to <dir>/<model>.color_out.fp32.bin (raw float32).
//
// Output rows (bench/run.sh collects them; GMAC is filled in from the conv shapes):
//   S,ort,<model>,ort,<fp32|int8>,<threads>,<variant>,<wall ms>,-
//   S,ort-kernels,<model>,ort,<fp32|int8>,<threads>,<variant>,<kernel ms>,-
//   E,ort,<model>,ort,int8,-,<psnr dB>,<rel L2>,<variant>
//   I,ort,<model>,<variant>,ops,<op type:count ...>   (the kernels ORT ran, from the profile)
//   X,ort,<model>,ort,<prec>,<threads>,<why>
'use strict';
const fs = require('fs');
const os = require('os');
const path = require('path');

function requireOrt() {
  const here = path.join(__dirname, '..', 'node', 'node_modules', 'onnxruntime-node');
  try {
    return require(here);
  } catch (e) {
    return require('onnxruntime-node');
  }
}

function parseArgs(argv) {
  const a = {dir: null, models: 'rdae8,rdae16,rdae32,unet16,deepfocus', variants: 'fp32,qdq_s8',
             threads: '1,2', reps: 3, warmup: 1, spin: '1'};
  for (let i = 2; i < argv.length; i += 2) {
    const k = argv[i].replace(/^--/, '');
    if (!(k in a) || i + 1 >= argv.length) {
      console.error('usage: ort_bench.js --dir DIR [--models ..] [--variants fp32,qdq_s8] [--threads 1,2] ' +
                    '[--reps N] [--warmup N] [--spin 0|1]');
      process.exit(2);
    }
    a[k] = argv[i + 1];
  }
  if (!a.dir) { console.error('ort_bench.js: --dir is required'); process.exit(2); }
  a.reps = +a.reps; a.warmup = +a.warmup;
  return a;
}

const emit = (...f) => process.stdout.write(f.join(',') + '\n');
const clean = (e) => String(e && e.message || e).replace(/[,\n]/g, ' ').slice(0, 300);
const median = (v) => {
  const s = [...v].sort((x, y) => x - y), n = s.length;
  return n % 2 ? s[n >> 1] : (s[n / 2 - 1] + s[n / 2]) / 2;
};

function loadInputs(ort, dir, model) {
  const meta = JSON.parse(fs.readFileSync(path.join(dir, model + '.inputs.json'), 'utf8'));
  const buf = fs.readFileSync(path.join(dir, model + '.inputs.bin'));
  const all = new Float32Array(buf.buffer, buf.byteOffset, buf.byteLength / 4);
  const feeds = {};
  for (const m of meta.inputs) {
    feeds[m.name] = new ort.Tensor('float32', all.subarray(m.offset, m.offset + m.length), m.dims);
  }
  return feeds;
}

// profile JSON -> per model_run: kernel ms sum; plus op-type counts of the last run
function parseProfile(file) {
  const ev = JSON.parse(fs.readFileSync(file, 'utf8'));
  const runs = ev.filter((e) => e.cat === 'Session' && e.name === 'model_run').sort((x, y) => x.ts - y.ts);
  const nodes = ev.filter((e) => e.cat === 'Node' && /_kernel_time$/.test(e.name));
  const sums = runs.map(() => 0);
  const ops = {};
  for (const n of nodes) {
    const i = runs.findIndex((r) => n.ts >= r.ts && n.ts <= r.ts + r.dur);
    if (i < 0) continue;
    sums[i] += n.dur / 1000;
    if (i === runs.length - 1) {
      const op = (n.args && n.args.op_name) || n.name;
      ops[op] = (ops[op] || 0) + 1;
    }
  }
  return {sums, ops};
}

function tonemap(x) { const v = x > 0 ? x : 0; return Math.pow(v / (1 + v), 1 / 2.2); }

function errorVs(out, ref) {
  let se = 0, d2 = 0, r2 = 0;
  for (let i = 0; i < ref.length; i++) {
    const t = tonemap(out[i]) - tonemap(ref[i]);
    se += t * t;
    const d = out[i] - ref[i];
    d2 += d * d;
    r2 += ref[i] * ref[i];
  }
  const mse = se / ref.length;
  return [mse === 0 ? Infinity : 10 * Math.log10(1 / mse), Math.sqrt(d2) / Math.max(Math.sqrt(r2), 1e-30)];
}

async function main() {
  const a = parseArgs(process.argv);
  const ort = requireOrt();
  const profDir = fs.mkdtempSync(path.join(os.tmpdir(), 'ort-prof-'));
  const threads = a.threads.split(',').map(Number);
  console.error(`ort: onnxruntime-node ${ort.env.versions ? ort.env.versions.node || '' : ''} ` +
                `(common ${ort.env.versions ? ort.env.versions.common : '?'})`);
  for (const model of a.models.split(',')) {
    let feeds;
    try {
      feeds = loadInputs(ort, a.dir, model);
    } catch (e) {
      emit('X', 'ort', model, 'ort', '-', '-', 'inputs: ' + clean(e));
      continue;
    }
    const ref = {};   // threads -> fp32 color_out
    for (const variant of a.variants.split(',')) {
      const prec = variant === 'fp32' ? 'fp32' : 'int8';
      const file = path.join(a.dir, `${model}.${variant}.onnx`);
      for (const t of threads) {
        const prefix = path.join(profDir, `${model}_${variant}_${t}`);
        let sess;
        try {
          sess = await ort.InferenceSession.create(file, {
            executionProviders: ['cpu'], graphOptimizationLevel: 'all', intraOpNumThreads: t,
            interOpNumThreads: 1, executionMode: 'sequential', enableProfiling: true,
            profileFilePrefix: prefix, logSeverityLevel: 3,
            extra: {session: {intra_op: {allow_spinning: a.spin === '0' ? '0' : '1'}}}});
        } catch (e) {
          emit('X', 'ort', model, 'ort', prec, t, `${variant}: session create failed: ` + clean(e));
          continue;
        }
        const wall = [];
        let out;
        try {
          for (let r = 0; r < a.warmup + a.reps; r++) {
            const t0 = process.hrtime.bigint();
            out = await sess.run(feeds);
            const ms = Number(process.hrtime.bigint() - t0) / 1e6;
            if (r >= a.warmup) wall.push(ms);
          }
        } catch (e) {
          emit('X', 'ort', model, 'ort', prec, t, `${variant}: run failed: ` + clean(e));
          await sess.release();
          continue;
        }
        sess.endProfiling();
        await sess.release();
        const pf = fs.readdirSync(profDir).filter((f) => f.startsWith(path.basename(prefix) + '_'));
        let kern = [];
        if (pf.length) {
          const p = parseProfile(path.join(profDir, pf[pf.length - 1]));
          kern = p.sums.slice(a.warmup);
          const ops = Object.entries(p.ops).sort((x, y) => y[1] - x[1]).map(([k, v]) => `${k}:${v}`);
          if (t === threads[0]) emit('I', 'ort', model, variant, 'ops', ops.join(' '));
          for (const f of pf) fs.unlinkSync(path.join(profDir, f));
        }
        wall.forEach((ms) => emit('S', 'ort', model, 'ort', prec, t, variant, ms.toFixed(3), '-'));
        kern.forEach((ms) => emit('S', 'ort-kernels', model, 'ort', prec, t, variant, ms.toFixed(3), '-'));
        console.error(`ort: ${model} ${variant} ${t} thr: median wall ${median(wall).toFixed(1)} ms, ` +
                      `kernels ${kern.length ? median(kern).toFixed(1) : '?'} ms`);
        const y = out.color_out.data;
        if (prec === 'fp32') {
          ref[t] = Float32Array.from(y);
          if (t === threads[0]) {   // the fp32 reference output, for bench/fovea_bench.sh
            fs.writeFileSync(path.join(a.dir, `${model}.color_out.fp32.bin`), Buffer.from(ref[t].buffer));
          }
        } else if (ref[t] && t === threads[0]) {   // the same for every thread count
          const [psnr, rel] = errorVs(y, ref[t]);
          emit('E', 'ort', model, 'ort', 'int8', '-', psnr.toFixed(2), rel.toPrecision(4), variant);
        }
      }
    }
  }
  fs.rmSync(profDir, {recursive: true, force: true});
}

main().catch((e) => { console.error(e); process.exit(1); });
