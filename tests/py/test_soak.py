"""A soak of the generated int8 recurrent denoiser (issue 8): rdae8 at 16x16,
compiled with fovea compile and built with the generated Makefile.

  10,000 frames  a cycle of the 8 fixture frames of seq_09001 (16x16 crops,
                 .npy frame directories; the sequence is 10,000 symlinks into
                 them, so the float path sees exactly the same inputs), with
                 the recurrent state carried throughout: no NaN or Inf in any
                 output, the arena canaries intact (model_run checks them after
                 every frame), and the error against the float reference
                 (fovea run --precision fp32 on the same sequence) at
                 checkpoints of the same cycle phase not growing: tone-mapped
                 PSNR at every checkpoint within 1 dB of the first cycle's
                 and above 25 dB.
  memory         peak RSS of model_run (GNU time) for 1,000 and 30,000 frames of
                 --repeat: the same to within 16 bytes per extra frame (its
                 timing array, kept for the median, and qsort's buffer for it)
                 plus 256 KiB; fovea run (fp32) for 1,000 and 4,000 frames: within
                 1 MiB (its glob of frame paths grows with the sequence).
  reset          the fv_model interface's reset (model_run does not expose it):
                 a small driver linked against the generated libmodel.a runs
                 5,000 frames, resets, runs another sequence, and must give
                 bit for bit what a fresh context gives; fovea run --frames over
                 two sequence directories resets at the second (EXR path).

Under make test SANITIZE=1 the sequence is 2,000 frames."""
import functools
import glob
import os
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

import fvtest
from fvtest import FOVEA, ROOT


def test(fn):
    """fvtest.test, printing how long each test took."""
    @functools.wraps(fn)
    def timed():
        t0 = time.monotonic()
        try:
            fn()
        finally:
            print(f"  ({time.monotonic() - t0:.1f} s)")
    return fvtest.test(timed)

SANITIZE = "--sanitize" in sys.argv
FRAMES = 2000 if SANITIZE else 10000
SIZE = 16
CYCLE = 8
DENOISE = os.path.join(ROOT, "tests", "data", "denoise")
TMP = tempfile.mkdtemp(prefix="fovea-soak-")
PSNR_SLACK_DB = 1.0
PSNR_FLOOR_DB = 25.0
INPUTS = [("color", ["color.R", "color.G", "color.B"]), ("albedo", ["albedo.R", "albedo.G", "albedo.B"]),
          ("normal", ["normal.X", "normal.Y", "normal.Z"]), ("depth", ["depth.Z"]), ("roughness", ["roughness.Y"])]


def sh(cmd, env=None, cwd=None):
    r = subprocess.run(cmd, capture_output=True, text=True, errors="replace", env=env, cwd=cwd)
    assert r.returncode == 0, f"{' '.join(cmd)}: exit {r.returncode}: {(r.stderr or r.stdout).strip()[-2000:]}"
    return r.stdout


def read_exr(path):
    import OpenImageIO as oiio
    inp = oiio.ImageInput.open(path)
    spec = inp.spec()
    data = inp.read_image(format="float")
    inp.close()
    return {n: data[:, :, i].copy() for i, n in enumerate(spec.channelnames)}


def tonemap(x):
    x = np.maximum(x, 0)
    return (x / (1 + x)) ** (1 / 2.2)


def psnr(a, b):
    mse = float(np.mean((tonemap(a) - tonemap(b)) ** 2))
    return float("inf") if mse == 0 else -10 * np.log10(mse)


def scratch_dir(name):
    """Where fovea run writes its 10,000 frames (six .npy files each, synced):
    a tmpfs when there is one, else the temporary directory."""
    base = "/dev/shm" if os.path.isdir("/dev/shm") and os.access("/dev/shm", os.W_OK) else TMP
    return tempfile.mkdtemp(dir=base, prefix=f"fovea-soak-{name}-")


def rss_kib(cmd):
    """Runs cmd; returns its peak RSS in KiB.  Measured by /usr/bin/time (GNU
    time, %M) rather than wait4 from here: a child forked from this Python
    process starts with its whole address space, which would be the peak."""
    f = os.path.join(TMP, "rss.txt")
    # without address-space randomisation: with it the same run's peak varies by ~300 KiB
    norand = ["setarch", os.uname().machine, "-R"] if shutil.which("setarch") else []
    r = subprocess.run([*norand, "/usr/bin/time", "-f", "%M", "-o", f, *cmd], stdout=subprocess.DEVNULL,
                       stderr=subprocess.PIPE, text=True, errors="replace")
    assert r.returncode == 0, f"{' '.join(cmd)}: exit {r.returncode}: {r.stderr[-1000:]}"
    return int(open(f).read().split()[-1])


_cache = {}


def setup():
    """The frame cycle, its calibration, the generated model, the sequence."""
    if _cache:
        return _cache
    c = _cache
    c["model"] = os.path.join(TMP, "rdae8.onnx")  # one version of the zoo model for the whole run
    shutil.copyfile(os.path.join(ROOT, "models", "rdae8.onnx"), c["model"])
    cyc = os.path.join(TMP, "cycle")
    for i, f in enumerate(sorted(glob.glob(os.path.join(DENOISE, "seq_09001", "*.exr")))[:CYCLE]):
        ch = read_exr(f)
        d = os.path.join(cyc, f"f{i}")
        os.makedirs(d)
        for name, chans in INPUTS:
            np.save(os.path.join(d, name + ".npy"),
                    np.ascontiguousarray(np.stack([ch[k][56:56 + SIZE, 56:56 + SIZE] for k in chans])[None], np.float32))
    c["cycle"] = cyc
    c["q"] = os.path.join(TMP, "rdae8.fvq")
    sh([FOVEA, "calibrate", c["model"], "--frames", os.path.join(cyc, "*"), "-o", c["q"]])
    c["gen"] = os.path.join(TMP, "gen")
    sh([FOVEA, "compile", c["model"], "--precision", "int8", "--qparams", c["q"], "--board", "host",
        "--size", f"{SIZE}x{SIZE}", "-o", c["gen"]])
    sh(["make", "-s", "-C", c["gen"], "model_run", "libmodel.a"])
    seq = os.path.join(TMP, "seq")
    os.makedirs(seq)
    for i in range(FRAMES):
        os.symlink(os.path.join(cyc, f"f{i % CYCLE}"), os.path.join(seq, f"{i:05d}"))
    c["seq"] = seq
    return c


@test
def ten_thousand_frames_finite_and_error_bounded():
    c = setup()
    out8 = os.path.join(TMP, "out_int8")
    log = sh([os.path.join(c["gen"], "model_run"), "--frames", os.path.join(c["seq"], "*"), "--out", out8])
    print("  " + log.strip())
    bad = []
    for i in range(FRAMES):
        y = np.load(os.path.join(out8, f"{i:05d}", "color_out.npy"))
        if not np.all(np.isfinite(y)):
            bad.append(i)
    assert not bad, f"{len(bad)} frames with NaN/Inf, first {bad[:5]}"
    out32 = scratch_dir("fp32")
    try:
        sh([FOVEA, "run", c["model"], "--precision", "fp32", "--frames", os.path.join(c["seq"], "*"), "--out", out32])
        # checkpoints: the whole first cycle, then the same cycle phases late in the run
        first = list(range(CYCLE))
        late = sorted({k * CYCLE + p for k in [12, FRAMES // CYCLE // 10, FRAMES // CYCLE // 2, FRAMES // CYCLE - 1]
                       for p in range(CYCLE)})
        db = {}
        for i in first + late:
            a = np.load(os.path.join(out8, f"{i:05d}", "color_out.npy"))
            b = np.load(os.path.join(out32, f"{i:05d}", "color_out.npy"))
            db[i] = psnr(a, b)
    finally:
        shutil.rmtree(out32, ignore_errors=True)
    base = {p: db[p] for p in first}
    print("  int8 (generated) vs fp32, tone-mapped PSNR dB by frame:")
    for k in range(0, len(late), CYCLE):
        row = late[k:k + CYCLE]
        print(f"    frames {row[0]:5d}-{row[-1]:5d}: " + " ".join(f"{db[i]:6.2f}" for i in row))
    print(f"    first cycle 0-{CYCLE - 1}:      " + " ".join(f"{base[p]:6.2f}" for p in first))
    worse = [(i, db[i], base[i % CYCLE]) for i in late if db[i] < base[i % CYCLE] - PSNR_SLACK_DB]
    assert not worse, f"error grew: (frame, dB, same phase in the first cycle): {worse[:8]}"
    low = [(i, db[i]) for i in first + late if db[i] < PSNR_FLOOR_DB]
    assert not low, f"PSNR below {PSNR_FLOOR_DB} dB: {low[:8]}"


@test
def peak_memory_does_not_grow_with_frames():
    c = setup()
    runner = os.path.join(c["gen"], "model_run")
    # 1,000 and 30,000 frames of --repeat (not FRAMES: model_run is not a sanitizer
    # build, and a longer run separates a leak from noise); the least of two runs
    # each.  Allowed: model_run's 8 bytes of timing per frame for its median, as
    # much again for glibc qsort's merge buffer, and 256 KiB for the peak's
    # run-to-run spread (two 128 KiB heap steps).  A leak of one malloc per frame
    # (>= 32 bytes of heap) would exceed it.
    long_run = 30000
    r1 = min(rss_kib([runner, "--frames", os.path.join(c["cycle"], "*"), "--repeat", str(1000 // CYCLE), "--out",
                      os.path.join(TMP, "rss1")]) for _ in range(2))
    r10 = min(rss_kib([runner, "--frames", os.path.join(c["cycle"], "*"), "--repeat", str(long_run // CYCLE), "--out",
                       os.path.join(TMP, "rss10")]) for _ in range(2))
    allowed = (16 * (long_run - 1000)) // 1024 + 256
    print(f"  model_run peak RSS: {r1} KiB for 1000 frames, {r10} KiB for {long_run} (allowed growth {allowed} KiB)")
    assert r10 - r1 <= allowed, f"peak RSS grew by {r10 - r1} KiB"
    # fovea run (the float reference) over 1,000 and 4,000 frames of the sequence: the glob of
    # frame paths grows with the sequence (~0.1 KiB per frame), the rest must not
    runs = {}
    for n in [1000, 4000]:
        sub = os.path.join(TMP, f"seq_{n}")
        os.makedirs(sub)
        for i in range(min(n, FRAMES)):
            os.symlink(os.path.join(c["cycle"], f"f{i % CYCLE}"), os.path.join(sub, f"{i:05d}"))
        out = scratch_dir(f"rss{n}")
        try:
            runs[n] = rss_kib([FOVEA, "run", c["model"], "--precision", "fp32", "--frames", os.path.join(sub, "*"),
                               "--out", out])
        finally:
            shutil.rmtree(out, ignore_errors=True)
    grow = runs[4000] - runs[1000]
    print(f"  fovea run fp32 peak RSS: {runs[1000]} KiB for 1000 frames, {runs[4000]} KiB for 4000")
    assert grow <= 1024, f"fovea run peak RSS grew by {grow} KiB over 3000 more frames"


DRIVER = r"""
/* Drives a generated model through include/fovea/model.h, reset included.
 *   reset_driver --list                      input names and float counts
 *   reset_driver A_FILE N B_FILE... OUT      see test_soak.py */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "model.h"

static size_t count(const fv_model_io *io) { return (size_t)io->dims[0] * io->dims[1] * io->dims[2] * io->dims[3]; }

static size_t frame_floats(const fv_model *m) {
  size_t n = 0;
  for (int i = 0; i < m->num_inputs; i++) n += count(&m->inputs[i]);
  return n;
}

static float *load(const char *path, size_t n) {
  float *b = malloc(n * sizeof *b);
  FILE *f = fopen(path, "rb");
  if (!b || !f || fread(b, sizeof *b, n, f) != n) { fprintf(stderr, "%s: cannot read %zu floats\n", path, n); exit(1); }
  fclose(f);
  return b;
}

static void run(const fv_model *m, void *ctx, const float *frame, float *out) {
  const float *ins[16];
  float *outs[16];
  size_t off = 0;
  for (int i = 0; i < m->num_inputs; i++) ins[i] = frame + off, off += count(&m->inputs[i]);
  outs[0] = out;
  for (int j = 1; j < m->num_outputs; j++) outs[j] = malloc(count(&m->outputs[j]) * sizeof(float));
  if (m->run(ctx, ins, outs)) { fprintf(stderr, "run failed\n"); exit(1); }
  for (int j = 1; j < m->num_outputs; j++) free(outs[j]);
}

static void *aligned(size_t size, size_t align) {
  void *p = aligned_alloc(align, (size + align - 1) / align * align);
  if (!p) exit(1);
  return p;
}

int main(int argc, char **argv) {
  const fv_model *m = &fv_compiled_model;
  if (argc == 2 && !strcmp(argv[1], "--list")) {
    for (int i = 0; i < m->num_inputs; i++) printf("%s %zu\n", m->inputs[i].name, count(&m->inputs[i]));
    return 0;
  }
  if (argc < 5) return 2;
  size_t nf = frame_floats(m), no = count(&m->outputs[0]);
  float *a = load(argv[1], nf);
  long n = atol(argv[2]);
  int nb = argc - 4;
  float **b = malloc(nb * sizeof *b);
  for (int k = 0; k < nb; k++) b[k] = load(argv[3 + k], nf);
  void *ctx = aligned(m->context_size, m->align), *arena = aligned(m->arena_size, m->align), *state = aligned(m->state_size, m->align);
  float *res = malloc((size_t)3 * nb * no * sizeof *res), *tmp = malloc(no * sizeof *tmp);
  /* 0: N frames of A, reset, the B frames; 1: a fresh context, the B frames; 2: N of A, then B, no reset */
  for (int mode = 0; mode < 3; mode++) {
    if (m->init(ctx, arena, state)) return 1;
    if (mode != 1)
      for (long i = 0; i < n; i++) run(m, ctx, a, tmp);
    if (mode == 0) m->reset(ctx);
    for (int k = 0; k < nb; k++) run(m, ctx, b[k], res + ((size_t)mode * nb + k) * no);
  }
  FILE *f = fopen(argv[argc - 1], "wb");
  if (!f || fwrite(res, sizeof *res, (size_t)3 * nb * no, f) != (size_t)3 * nb * no || fclose(f)) return 1;
  return 0;
}
"""


@test
def reset_mid_sequence_restarts_the_state():
    c = setup()
    gen = c["gen"]
    src = os.path.join(TMP, "reset_driver.c")
    open(src, "w").write(DRIVER)
    drv = os.path.join(TMP, "reset_driver")
    sh(["gcc", "-std=c11", "-O2", "-I", gen, "-I", os.path.join(gen, "fovea", "include"), src,
        os.path.join(gen, "libmodel.a"), "-lm", "-o", drv])
    names = [l.split()[0] for l in sh([drv, "--list"]).splitlines()]

    def frame_file(frame_dir, path):
        np.concatenate([np.load(os.path.join(frame_dir, n + ".npy")).ravel() for n in names]).astype(np.float32).tofile(path)
        return path
    a = frame_file(os.path.join(c["cycle"], "f3"), os.path.join(TMP, "a.f32"))
    # the second sequence: the first frames of seq_09002
    bs = []
    for i, f in enumerate(sorted(glob.glob(os.path.join(DENOISE, "seq_09002", "*.exr")))[:4]):
        ch = read_exr(f)
        d = os.path.join(TMP, "seq_b", f"f{i}")
        os.makedirs(d)
        for name, chans in INPUTS:
            np.save(os.path.join(d, name + ".npy"),
                    np.stack([ch[k][56:56 + SIZE, 56:56 + SIZE] for k in chans])[None].astype(np.float32))
        bs.append(frame_file(d, os.path.join(TMP, f"b{i}.f32")))
    out = os.path.join(TMP, "reset.f32")
    n = 5000 if not SANITIZE else 500
    sh([drv, a, str(n), *bs, out])
    r = np.fromfile(out, np.float32).reshape(3, len(bs), -1)
    assert np.all(np.isfinite(r))
    assert r[0].tobytes() == r[1].tobytes(), \
        f"after reset: max |diff| {np.abs(r[0] - r[1]).max()} against a fresh context"
    diff = float(np.abs(r[2] - r[1]).max())
    print(f"  after {n} frames: reset == fresh context (bit for bit); without reset max |diff| {diff:.4g}")
    assert diff > 0, "the state made no difference: the reset check proves nothing"
    # the generated code's frames after the reset are the integer reference's on that sequence alone
    ref = os.path.join(TMP, "ref_b")
    sh([FOVEA, "run", c["model"], "--precision", "int8", "--qparams", c["q"], "--frames", os.path.join(TMP, "seq_b", "*"),
        "--out", ref])
    for k in range(len(bs)):
        y = np.load(os.path.join(ref, f"f{k}", "color_out.npy")).ravel()
        assert y.tobytes() == r[0, k].tobytes(), f"frame b{k} after reset differs from the integer reference"


@test
def fovea_run_resets_at_a_new_sequence_directory():
    """EXR frames over two directories: the second sequence's frames equal a run
    of that sequence alone (int8 reference), i.e. the state was reset."""
    c = setup()
    root = os.path.join(TMP, "two")
    for tag, s in [("a", "seq_09001"), ("b", "seq_09002")]:
        os.makedirs(os.path.join(root, s))
        for f in sorted(glob.glob(os.path.join(DENOISE, s, "frame_00[0-2].exr"))):
            # distinct names: outputs are named by the frame's basename
            shutil.copy(f, os.path.join(root, s, tag + "_" + os.path.basename(f)))
    both, alone = os.path.join(TMP, "both"), os.path.join(TMP, "alone")
    q = c["q"]
    sh([FOVEA, "run", c["model"], "--precision", "int8", "--qparams", q, "--frames", os.path.join(root, "*", "*.exr"),
        "--out", both])
    sh([FOVEA, "run", c["model"], "--precision", "int8", "--qparams", q, "--frames",
        os.path.join(root, "seq_09002", "*.exr"), "--out", alone])
    for f in sorted(os.listdir(alone)):
        assert read_exr(os.path.join(both, f))["color.R"].tobytes() == read_exr(os.path.join(alone, f))["color.R"].tobytes(), f


if __name__ == "__main__":
    try:
        fvtest.main()
    finally:
        shutil.rmtree(TMP, ignore_errors=True)
