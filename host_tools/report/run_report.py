"""make report, the measuring half (docs/report.md): every zoo model x precision
(fp32, fp16, int8, mixed), 1 and 2 threads:

  A  in parallel (REPORT_JOBS, default 2): calibrate int8/mixed on the calibration
     set; run the host reference (`fovea run --precision P`) on the evaluation set
     and score it (`fovea compare`); generate and build model_run_profile at the
     fixtures' 128x128 and, for fp32/int8/mixed, 1280x720; model_run_mt (2 threads)
  B  one at a time, nothing else of ours running: time the generated code
     (model_run_profile, a trace per run, `fovea profile`; model_run_mt), the classical
     baselines (`fovea baseline --time`, the filter alone), and `fovea budget --calibrate-host`
  C  the cost model of every board at 1280x720 (`fovea budget`)

Writes build/report/results.json (tables.py, plot.py and crops.py read it) and
keeps every intermediate file under build/report/work/ and the commands with
their times in build/report/log.txt.

Environment: REPORT_MODELS (comma list), REPORT_PRECISIONS, REPORT_JOBS,
REPORT_MIXED_PSNR (the mixed budget for every model; default MIXED_PSNR below), REPORT_NO_720P=1
(skip the int8 1280x720 runs), REPORT_OUT, FOVEA_BIN.
"""
import concurrent.futures
import csv
import glob
import hashlib
import os
import re
import shlex
import shutil
import subprocess
import sys
import threading
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from common import (BOARD_SIZE, BOARDS, FOVEA, OUT, PRECISIONS, RESULTS, ROOT, SCALE_720P, TASKS, TIME_SIZE, ZOO,
                    model_path, save_json, task_of)

W = os.path.join(OUT, "work")
LOG = os.path.join(OUT, "log.txt")
_lock = threading.Lock()
_obj_locks = {}
T0 = time.time()


def log(msg):
    with _lock:
        with open(LOG, "a") as f:
            f.write(msg + "\n")
        print(msg, flush=True)


CPU = {"s": 0.0}


def sh(cmd, cwd=None, quiet=False):
    """Runs cmd (a list); returns (rc, stdout, stderr, seconds). The child's CPU
    time (with what it waited for: make's compilers) is added to CPU["s"]."""
    t = time.time()
    p = subprocess.Popen(cmd, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, errors="replace")
    got = {}
    readers = [threading.Thread(target=lambda k, f: got.__setitem__(k, f.read()), args=(k, f))
               for k, f in (("out", p.stdout), ("err", p.stderr))]
    for th in readers:
        th.start()
    _, status, ru = os.wait4(p.pid, 0)
    for th in readers:
        th.join()
    p.stdout.close()
    p.stderr.close()
    p.returncode = rc = os.waitstatus_to_exitcode(status)
    dt, cpu = time.time() - t, ru.ru_utime + ru.ru_stime
    out, err = got.get("out", ""), got.get("err", "")
    short = " ".join(os.path.relpath(c, ROOT) if c.startswith(ROOT) else c for c in cmd)
    with _lock:
        CPU["s"] += cpu
        with open(LOG, "a") as f:
            f.write(f"[{time.time() - T0:7.1f}s] ({dt:6.2f}s, cpu {cpu:6.2f}s, rc={rc}) {short}\n")
            if rc:
                f.write("    " + (err.strip() or out.strip())[-1500:].replace("\n", "\n    ") + "\n")
    if not quiet:
        print(f"  {dt:6.1f}s  {short[:150]}", flush=True)
    return rc, out, err, dt


def first_error(out, err):
    lines = [l for l in (err or out).strip().splitlines() if l.strip()]
    return lines[-1][:300] if lines else "failed"


def loadavg():
    try:
        return open("/proc/loadavg").read().split()[:3]
    except OSError:
        return ["?", "?", "?"]


# ---- stage A: calibration, reference runs and scores, builds -------------------------------

# The mixed search (fovea calibrate --budget-psnr) promotes layers to fp16 an eighth at a time,
# each round a full evaluation over the calibration frames: a budget about 0.7 dB above all-int8
# (as measured on the committed models) stops it after a round or two. A budget that all-fp16
# cannot meet is retried halfway between all-int8 and the best round; one that all-int8 already
# meets (mixed would be int8), 0.7 dB above all-int8 (and if that fails, as first given).
MIXED_PSNR = {"rdae8": 47.5, "rdae16": 48.0, "rdae32": 45.5, "unet16": 48.0, "deepfocus": 51.5}

ROUND = re.compile(r"mixed: round (\d+): (\d+) layers fp16, output PSNR ([-0-9.inf]+) dB, cost ([0-9.]+) of all-int8")


def calibrate(model, res):
    task = TASKS[task_of(model)]
    q = os.path.join(W, "q", model + ".fvq")
    budget = float(os.environ.get("REPORT_MIXED_PSNR", MIXED_PSNR.get(model, 45.0)))
    info = {"calib_set": task["calib_name"], "qparams": os.path.relpath(q, ROOT), "seconds": 0.0, "tries": []}
    for attempt in range(3):
        rc, out, err, dt = sh([FOVEA, "calibrate", model_path(model), "--frames", task["calib_glob"], "--budget-psnr",
                               f"{budget:.2f}", "-o", q])
        info["seconds"] += dt
        rounds = [(int(a), int(b), float(c), float(d)) for a, b, c, d in ROUND.findall(out + err)]
        info["tries"].append({"budget_psnr": budget, "rc": rc, "rounds": rounds})
        if rc == 0 and attempt == 0 and rounds and rounds[-1][1] == 0 and "mixed" in os.environ.get(
                "REPORT_PRECISIONS", "mixed"):
            # all-int8 already meets the budget, so mixed would be int8: aim 0.7 dB above all-int8 instead
            budget = round(rounds[0][2] + 0.7, 2)
            continue
        if rc == 0:
            info.update(budget_psnr=budget, int8_psnr_vs_fp32=rounds[0][2] if rounds else None,
                        mixed_psnr_vs_fp32=rounds[-1][2] if rounds else None,
                        mixed_fp16_layers=rounds[-1][1] if rounds else 0,
                        mixed_cost_vs_int8=rounds[-1][3] if rounds else 1.0)
            break
        if "not met even with every layer in fp16" in err and len(rounds) >= 2 and attempt == 0:
            # halfway between all-int8 and all-fp16 (both measured in the failed search)
            budget = round((rounds[0][2] + max(r[2] for r in rounds)) / 2, 2)
            continue
        if attempt == 1 and info["tries"][0]["rc"] == 0:
            budget = info["tries"][0]["budget_psnr"]  # the raised budget failed: back to the first one
            continue
        info["error"] = first_error(out, err)
        break
    res["calibration"][model] = info
    return info


def retinal_images(frames_glob, key):
    """`fovea retinal` on every plane file of frames_glob (the accommodation, pupil and
    focal length from its header) into work/retinal/KEY; returns (glob, error)."""
    out_dir = os.path.join(W, "retinal", key)
    shutil.rmtree(out_dir, ignore_errors=True)
    os.makedirs(out_dir)
    for f in sorted(glob.glob(frames_glob)):
        rc, out, err, _ = sh([FOVEA, "retinal", f, "-o", os.path.join(out_dir, os.path.basename(f))], quiet=True)
        if rc:
            return None, "fovea retinal: " + first_error(out, err)
    return os.path.join(out_dir, "*.exr"), None


def score(model_or_method, frames_glob, task, key, planes=True):
    """fovea compare against the converged reference; the mean row.  Plane files
    (a retinal task, planes=True) are scored by their retinal images."""
    retinal = None
    if TASKS[task].get("retinal") and planes:
        frames_glob, error = retinal_images(frames_glob, key)
        if error:
            return {"error": error}
        retinal = os.path.relpath(os.path.dirname(frames_glob), ROOT)
    csvp = os.path.join(W, "scores", key + ".csv")
    rc, out, err, _ = sh([FOVEA, "compare", "--frames", frames_glob, "--reference", TASKS[task]["eval"], "--csv", csvp],
                         quiet=True)
    if rc:
        return {"error": first_error(out, err)}
    rows = list(csv.DictReader(open(csvp)))
    mean = [r for r in rows if r["frame"] == "mean"][0]
    f = lambda v: float(v) if v not in ("", None) else None
    s = {"rmse": f(mean["rmse"]), "psnr_db": f(mean["psnr_db"]), "ssim": f(mean["ssim"]),
         "temporal": f(mean["temporal_l1"]) if task == "denoise" else None, "frames": len(rows) - 1,
         "per_frame_psnr": [f(r["psnr_db"]) for r in rows if r["frame"] != "mean"]}
    if retinal:
        s["retinal"] = retinal
    return s


def reference_run(model, prec, res, dump=None):
    task = task_of(model)
    key = f"{model}_{prec}"
    out_dir = os.path.join(W, "run", key)
    shutil.rmtree(out_dir, ignore_errors=True)
    cmd = [FOVEA, "run", model_path(model), "--precision", prec, "--frames", TASKS[task]["eval"], "--out", out_dir]
    if prec in ("int8", "mixed"):
        cmd += ["--qparams", os.path.join(W, "q", model + ".fvq")]
    if dump:
        cmd += ["--dump-inputs", dump]
    rc, out, err, dt = sh(cmd)
    entry = res["configs"].setdefault(key, {"model": model, "precision": prec, "task": task})
    entry["reference_run_s"] = dt
    if rc:
        entry["error"] = "fovea run: " + first_error(out, err)
        return
    entry["outputs"] = os.path.relpath(out_dir, ROOT)
    entry["score"] = score(model, os.path.join(out_dir, "*.exr"), task, key)


def make_target(gen, target="model_run_profile", make_vars=()):
    """`make -C GEN TARGET` (model_run_profile; model_run_mt with THREADS=N), its
    one compile-and-link command split into a compile per source and a link,
    with the runtime's sources (fovea/, the same in every generated directory)
    compiled once per content and flags into work/objcache: the same program,
    built once per kernel instead of 25 times. Falls back to plain make when
    the rule is not one command."""
    rc, out, err, dt = sh(["make", "-B", "-n", "-C", gen, *make_vars, target], quiet=True)
    cmds = [l for l in out.splitlines() if l.rstrip().endswith("-o " + target)]
    if rc or len(cmds) != 1:
        return sh(["make", "-C", gen, *make_vars, target], quiet=True)
    args = shlex.split(cmds[0])
    o = args.index("-o")
    cc, rest = args[0], args[1:o] + args[o + 2:]
    srcs = [a for a in rest if a.endswith(".c")]
    libs = [a for a in rest if a.startswith("-l")]
    flags = [a for a in rest if a not in srcs and a not in libs]
    hdr = hashlib.sha256()
    for h in sorted(glob.glob(os.path.join(gen, "fovea", "**", "*.h"), recursive=True)):
        hdr.update(h[len(gen):].encode() + open(h, "rb").read())
    cache = os.path.join(W, "objcache")
    os.makedirs(cache, exist_ok=True)
    objs, total = [], dt
    for src in srcs:
        text = open(os.path.join(gen, src), "rb").read()
        if src.startswith("fovea/"):
            key = hashlib.sha256(" ".join([cc] + flags).encode() + hdr.digest() + src.encode() + text).hexdigest()[:24]
            obj = os.path.join(cache, key + ".o")
        else:
            obj = os.path.join(gen, f"{src[:-2].replace('/', '_')}.{target}.o")  # model.c, weights.c: per target
        with _lock:
            key_lock = _obj_locks.setdefault(obj, threading.Lock())
        with key_lock:  # a kernel another build is compiling: wait for its object
            if not os.path.exists(obj):
                tmp = f"{obj}.{threading.get_ident()}.tmp"
                rc, out, err, dt = sh([cc] + flags + ["-c", src, "-o", tmp], cwd=gen, quiet=True)
                total += dt
                if rc:
                    return rc, out, err, total
                os.replace(tmp, obj)
        objs.append(obj)
    rc, out, err, dt = sh([cc] + flags + objs + libs + ["-o", target], cwd=gen, quiet=True)
    return rc, out, err, total + dt


def build(model, prec, size, res, tag, threads2=False):
    key = f"{model}_{prec}"
    gen = os.path.join(W, "gen", f"{key}_{tag}")
    shutil.rmtree(gen, ignore_errors=True)
    cmd = [FOVEA, "compile", model_path(model), "--precision", prec, "--board", "host", "--size", f"{size[0]}x{size[1]}",
           "-o", gen]
    if prec in ("int8", "mixed"):
        cmd += ["--qparams", os.path.join(W, "q", model + ".fvq")]
    entry = res["configs"].setdefault(key, {"model": model, "precision": prec, "task": task_of(model)})
    rc, out, err, dt = sh(cmd)
    if rc:
        entry[f"build_{tag}_error"] = "fovea compile: " + first_error(out, err)
        return
    rc, out2, err, dt2 = make_target(gen)
    if rc and "undefined reference to `fv_f16_from_f32'" in err and not os.path.exists(os.path.join(gen, "fovea", "fp16.c")):
        # codegen before 3809104: conv2d_f32_ref.c (since the fp16-acc16 mode) called runtime/fp16.c,
        # which the emitter copied only for fp16 models; kept as a fallback for older trees
        shutil.copy(os.path.join(ROOT, "runtime", "fp16.c"), os.path.join(gen, "fovea", "fp16.c"))
        entry["build_workaround"] = "runtime/fp16.c added to the generated fp32 code (emitter omits it)"
        rc, out2, err, dt3 = make_target(gen)
        dt2 += dt3
    entry[f"build_{tag}_s"] = dt + dt2
    if rc:
        entry[f"build_{tag}_error"] = "make model_run_profile: " + first_error("", err)
        return
    entry[f"gen_{tag}"] = os.path.relpath(gen, ROOT)
    m = re.search(r"(\d+) layers, ([0-9.]+) GMAC/frame, arena (\d+) bytes", out)
    if m:
        entry[f"layers_{tag}"], entry[f"gmac_{tag}"], entry[f"arena_{tag}"] = int(m.group(1)), float(m.group(2)), int(m.group(3))
    if threads2:  # the generated Makefile's threaded runner (FV_THREADS: convolution rows over a pool)
        rc, out2, err, dt3 = make_target(gen, "model_run_mt", ("THREADS=2",))
        entry[f"build_{tag}_s"] += dt3
        if rc:
            entry[f"build_{tag}_mt_error"] = "make model_run_mt: " + first_error("", err)
        else:
            entry[f"mt_{tag}"] = os.path.relpath(os.path.join(gen, "model_run_mt"), ROOT)


def run_pool(jobs, n):
    with concurrent.futures.ThreadPoolExecutor(max_workers=n) as ex:
        futs = [ex.submit(fn, *args) for fn, *args in jobs]
        for f in futs:
            f.result()


# ---- stage B: timing -----------------------------------------------------------------------

def profile_trace(key, entry, trace, size_tag, skip):
    pcsv = trace[:-5] + ".profile.csv"
    rc, out, err, _ = sh([FOVEA, "profile", trace, "--board", "host", "--frames-skip", str(skip), "--csv", pcsv], quiet=True)
    if rc:
        entry[f"time_{size_tag}_error"] = "fovea profile: " + first_error(out, err)
        return None
    rows = list(csv.DictReader(open(pcsv)))
    frame = [r for r in rows if r["layer"] == "frame"][0]
    sums = [r for r in rows if r["layer"] == "layers_sum"][0]
    m = re.search(r"(\d+) of (\d+) frames have a layer slice", out)
    t = {"median_ms": float(frame["median_ms"]), "p99_ms": float(frame["p99_ms"]), "min_ms": float(frame["min_ms"]),
         "layer_medians_sum_ms": float(sums["median_ms"]), "in_frame_sum_ms": float(sums["frame_ms"]),
         "frames": int(re.search(r": (\d+) frames, (\d+) skipped", out).group(1)), "skipped": skip,
         "interrupted_frames": int(m.group(1)) if m else 0, "trace": os.path.relpath(trace, ROOT),
         "profile_csv": os.path.relpath(pcsv, ROOT)}
    return t


MEDIAN = re.compile(r": (\d+) frames, median ([0-9.]+) ms/frame")


def time_threads(key, entry, inputs, repeat, tag):
    """model_run_mt (2 threads): the runner's own median over every frame run."""
    mt = entry.get(f"mt_{tag}")
    if not mt:
        return
    rc, out, err, dt = sh([os.path.join(ROOT, mt), "--frames", os.path.join(inputs, "*"), "--out",
                           os.path.join(W, "model_run", f"{key}_{tag}_mt"), "--repeat", str(repeat)])
    m = MEDIAN.search(out)
    if rc or not m:
        entry[f"time_{tag}_2t_error"] = "model_run_mt: " + first_error(out, err)
        return
    entry[f"time_{tag}_2t"] = {"median_ms": float(m.group(2)), "frames": int(m.group(1)), "wall_s": dt}


def time_config(key, entry, inputs, repeat, tag, size):
    time_threads(key, entry, inputs, repeat, tag)
    gen = entry.get(f"gen_{tag}")
    if not gen:
        return
    trace = os.path.join(W, "trace", f"{key}_{tag}.json")
    out_dir = os.path.join(W, "model_run", f"{key}_{tag}")
    rc, out, err, dt = sh([os.path.join(ROOT, gen, "model_run_profile"), "--frames", os.path.join(inputs, "*"), "--out",
                           out_dir, "--repeat", str(repeat), "--profile", trace])
    if rc:
        entry[f"time_{tag}_error"] = "model_run_profile: " + first_error(out, err)
        return
    t = profile_trace(key, entry, trace, tag, 1)
    if not t:
        return
    t["size"] = f"{size[0]}x{size[1]}"
    t["wall_s"] = dt
    entry[f"time_{tag}"] = t
    # the cost model per layer against this trace, at both sizes (docs/profiling.md, "The cost model, checked")
    if tag in ("128", "720p"):
        cal = trace[:-5] + ".calibrate.csv"
        cmd = [FOVEA, "budget", model_path(entry["model"]), "--calibrate-host", "--trace", trace, "--frames-skip", "1",
               "--size", t["size"], "--precision", entry["precision"], "--csv", cal]
        if entry["precision"] in ("int8", "mixed"):
            cmd += ["--qparams", os.path.join(W, "q", entry["model"] + ".fvq")]
        rc, out, err, _ = sh(cmd, quiet=True)
        if rc:
            entry["calibrate_host_error"] = first_error(out, err)
            return
        entry["calibrate_csv_" + tag] = os.path.relpath(cal, ROOT)
        if tag != "128":
            return
        rows = list(csv.DictReader(open(cal)))
        tot = rows[-1]
        conv = [r for r in rows[:-1] if r["op"] == "Conv" and r["measured_ms"]]
        other = [r for r in rows[:-1] if r["op"] != "Conv" and r["measured_ms"]]
        sm = lambda rs, k: sum(float(r[k]) for r in rs)
        entry["calibrate_host"] = {
            "csv": os.path.relpath(cal, ROOT), "predicted_ms_1core": float(tot["predicted_ms"]),
            "measured_layers_ms": sm(rows[:-1], "measured_ms") if all(r["measured_ms"] for r in rows[:-1]) else None,
            "conv_measured_ms": sm(conv, "measured_ms"), "conv_predicted_ms": sm(conv, "predicted_ms"),
            "other_measured_ms": sm(other, "measured_ms"), "other_predicted_ms": sm(other, "predicted_ms"),
            "conv_gmacs": sum(int(r["macs"]) for r in conv) / (sm(conv, "measured_ms") * 1e6) if conv else None}


def input_size(src):
    """(width, height) of the first image input of the first dumped frame."""
    import numpy as np
    for npy in sorted(glob.glob(os.path.join(sorted(glob.glob(os.path.join(src, "*")))[0], "*.npy"))):
        a = np.load(npy, mmap_mode="r")
        if a.ndim >= 2 and a.shape[-2] > 1:
            return a.shape[-1], a.shape[-2]
    return TIME_SIZE


def resize_inputs(src, dst, size, count):
    """Nearest-neighbour copies of the dumped frames at another size (for timing only):
    every input with more than one row (images, not the 1x1 scalars) is resized."""
    import numpy as np
    frames = sorted(glob.glob(os.path.join(src, "*")))[:count]
    shutil.rmtree(dst, ignore_errors=True)
    for fr in frames:
        d = os.path.join(dst, os.path.basename(fr))
        os.makedirs(d)
        for npy in glob.glob(os.path.join(fr, "*.npy")):
            a = np.load(npy)
            if a.ndim >= 2 and a.shape[-2] > 1:
                yi = np.arange(size[1]) * a.shape[-2] // size[1]
                xi = np.arange(size[0]) * a.shape[-1] // size[0]
                a = np.ascontiguousarray(a[..., yi[:, None], xi[None, :]])
            np.save(os.path.join(d, os.path.basename(npy)), a.astype(np.float32))


def time_baselines(res):
    """The filter's own wall time (`fovea baseline --time`: EXR reading and
    writing excluded), the median over the frames of a run, the median of 3
    runs, as the models' runner times them; its CPU time and the whole
    command's wall time per frame are kept alongside."""
    for task, t in TASKS.items():
        frames = sorted(glob.glob(t["eval"]))
        for b in t["baselines"]:
            out_dir = os.path.join(W, "baseline", b)
            filt, cpus, walls = [], [], []
            for rep in range(3):
                shutil.rmtree(out_dir, ignore_errors=True)
                rc, out, err, dt = sh([FOVEA, "baseline", b, "--frames", t["eval"], "--out", out_dir, "--time"])
                m = re.search(r"^filter ms per frame: median ([0-9.]+) .* cpu ([0-9.]+) ", out, re.M)
                if rc or not m:
                    res["baselines"][b] = {"task": task, "error": first_error(out, err) if rc else "no --time line"}
                    break
                filt.append(float(m.group(1)))
                cpus.append(float(m.group(2)))
                walls.append(dt / len(frames))
            if len(filt) < 3:
                continue
            filt.sort()
            cpus.sort()
            walls.sort()
            res["baselines"][b] = {"task": task, "ms_per_frame_128": filt[1], "runs_ms": filt,
                                   "cpu_ms_per_frame_128": cpus[1], "command_ms_per_frame_128": walls[1] * 1e3,
                                   "frames": len(frames), "outputs": os.path.relpath(out_dir, ROOT)}


# ---- stage C: cost model -------------------------------------------------------------------

def cost_models(res, models, precs):
    for model in models:
        for prec in precs:
            key = f"{model}_{prec}"
            entry = res["configs"].setdefault(key, {"model": model, "precision": prec, "task": task_of(model)})
            entry["cost"] = {}
            q = os.path.join(W, "q", model + ".fvq")
            if prec == "mixed" and not os.path.exists(q):
                continue
            for board in BOARDS:
                out_csv = os.path.join(W, "cost", f"{key}_{board}.csv")
                base = [FOVEA, "budget", model_path(model), "--board", board, "--size", f"{BOARD_SIZE[0]}x{BOARD_SIZE[1]}",
                        "--precision", prec, "--csv", out_csv] + (["--qparams", q] if prec in ("int8", "mixed") else [])
                rc, out, err, _ = sh(base, quiet=True)
                verdict = {0: "within", 1: "over"}.get(rc)
                budget = None
                if rc == 2 and "no budget for" in err:
                    rc, out, err, _ = sh(base + ["--estimate"], quiet=True)
                if rc not in (0, 1):
                    entry["cost"][board] = {"error": first_error(out, err)}
                    continue
                m = re.search(r"^budget: .*: ([0-9.]+) ms \(", out, re.M)
                if m:
                    budget = float(m.group(1))
                rows = list(csv.DictReader(open(out_csv)))
                tot = rows[-1]
                layers = rows[:-1]
                entry["cost"][board] = {
                    "ms": float(tot["predicted_ms"]), "compute_ms": float(tot["compute_ms"]),
                    "memory_ms": float(tot["memory_ms"]), "gmac": int(tot["macs"]) * 1e-9,
                    "mbytes": sum(int(r["bytes_in"]) + int(r["bytes_out"]) + int(r["bytes_w"]) for r in layers) * 1e-6,
                    "budget_ms": budget, "verdict": verdict if budget is not None else None}


# ---- main ----------------------------------------------------------------------------------

def main():
    global FOVEA
    models = [m for m in os.environ.get("REPORT_MODELS", ",".join(ZOO)).split(",") if m]
    precs = [p for p in os.environ.get("REPORT_PRECISIONS", ",".join(PRECISIONS)).split(",") if p]
    jobs = int(os.environ.get("REPORT_JOBS", "2"))
    # 1280x720 runs too, where a frame takes seconds, not minutes (fp16 is the scalar binary16 emulation)
    precs_720 = [] if os.environ.get("REPORT_NO_720P") else \
        [p for p in os.environ.get("REPORT_720P_PRECISIONS", "fp32,int8,mixed").split(",") if p in precs]
    if not os.access(FOVEA, os.X_OK):
        raise SystemExit(f"report: {FOVEA}: not built (make)")
    for m in models:
        if not os.path.exists(os.path.join(ROOT, "models", m + ".onnx")):
            raise SystemExit(f"report: models/{m}.onnx: no such model")
    shutil.rmtree(W, ignore_errors=True)
    for d in ("q", "run", "scores", "retinal", "gen", "trace", "model_run", "baseline", "cost", "inputs", "objcache", "models"):
        os.makedirs(os.path.join(W, d), exist_ok=True)
    # the binary too: build/host/fovea is rebuilt whenever anyone runs make
    os.makedirs(os.path.join(W, "bin"))
    shutil.copy2(FOVEA, os.path.join(W, "bin", "fovea"))
    FOVEA = os.path.join(W, "bin", "fovea")
    sha = {}
    for m in models:  # one version of each model for the whole run (common.MODEL_DIR)
        shutil.copy(os.path.join(ROOT, "models", m + ".onnx"), model_path(m))
        sha[m] = hashlib.sha256(open(model_path(m), "rb").read()).hexdigest()
    open(LOG, "w").close()
    git = subprocess.run(["git", "-C", ROOT, "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    dirty = subprocess.run(["git", "-C", ROOT, "status", "--porcelain", "--untracked-files=no"], capture_output=True,
                           text=True).stdout.strip()
    cpu = ""
    for line in open("/proc/cpuinfo"):
        if line.startswith("model name"):
            cpu = line.split(":", 1)[1].strip()
            break
    res = {"started": time.strftime("%Y-%m-%d %H:%M:%S"), "git": git + ("+dirty" if dirty else ""), "cpu": cpu,
           "nproc": os.cpu_count(), "models": models, "precisions": precs, "boards": BOARDS, "threads": [1, 2],
           "time_size": f"{TIME_SIZE[0]}x{TIME_SIZE[1]}", "board_size": f"{BOARD_SIZE[0]}x{BOARD_SIZE[1]}",
           "scale_720p": SCALE_720P, "tasks": {k: {"eval": v["eval_name"], "calib": v["calib_name"]} for k, v in TASKS.items()},
           "calibration": {}, "configs": {}, "baselines": {}, "inputs": {}, "load": {"start": loadavg()},
           "model_sha256": sha, "precisions_720p": precs_720}

    log(f"== report: {len(models)} models x {len(precs)} precisions, {jobs} jobs; {OUT}")
    # A1: calibrations, fp32/fp16 reference runs (the fp32 one of each task dumps the inputs) and builds
    dumped = set()
    a1, a2 = [], []
    warm = None
    if "int8" in precs or "mixed" in precs:  # the longest calibrations first
        for m in sorted(models, key=lambda m: -{"rdae32": 4, "rdae16": 3, "unet16": 2, "rdae8": 1}.get(m, 0)):
            a1.append((calibrate, m, res))
    if "int8" in precs:
        # the smallest calibration first, then its int8 build: the int8 kernels are compiled
        # (work/objcache) while the other calibrations run, and A2's builds reuse them
        warm = min(models, key=lambda m: 0 if task_of(m) == "focus" else 1 if m == "rdae8" else 2)
        a1.remove((calibrate, warm, res))
        a1.insert(0, (lambda m: (calibrate(m, res), build(m, "int8", TIME_SIZE, res, "128", "int8" not in precs_720)),
                      warm))
    for m in models:
        task = task_of(m)
        for p in precs:
            dump = None
            if p == "fp32" and task not in dumped:
                dump = os.path.join(W, "inputs", task)
                res["inputs"][task] = os.path.relpath(dump, ROOT)
                dumped.add(task)
            (a1 if p in ("fp32", "fp16") else a2).append((reference_run, m, p, res, dump))
            if not (m == warm and p == "int8"):
                (a1 if p in ("fp32", "fp16") else a2).append((build, m, p, TIME_SIZE, res, "128", p not in precs_720))
            if p in precs_720:
                (a1 if p in ("fp32", "fp16") else a2).append((build, m, p, BOARD_SIZE, res, "720p", True))
    # the timing inputs need an fp32 run per task; without fp32, dump from the first precision
    for task in {task_of(m) for m in models} - dumped:
        m = [x for x in models if task_of(x) == task][0]
        dump = os.path.join(W, "inputs", task)
        res["inputs"][task] = os.path.relpath(dump, ROOT)
        a1.append((sh, [FOVEA, "run", model_path(m), "--precision", "fp32", "--frames", TASKS[task]["eval"], "--out",
                        os.path.join(W, "run", "dump_" + task), "--dump-inputs", dump]))
    log("== A1: calibration, fp32/fp16 reference runs and builds")
    run_pool(a1, jobs)
    log("== A2: int8/mixed reference runs and builds")
    run_pool(a2, jobs)
    res["stage_a_s"] = time.time() - T0

    log("== B: timing, one process at a time")
    res["load"]["timing_start"] = loadavg()
    tb = time.time()
    timing_inputs = {}
    for task, src in list(res["inputs"].items()):
        timing_inputs[task] = os.path.join(ROOT, src)
        if input_size(timing_inputs[task]) != TIME_SIZE:  # the display stack is 64x64: timed at 128x128 too
            timing_inputs[task] = os.path.join(W, "inputs", task + "_128")
            resize_inputs(os.path.join(ROOT, src), timing_inputs[task], TIME_SIZE, 1 << 30)
            res.setdefault("inputs_resized_128", []).append(task)
        if precs_720:
            resize_inputs(os.path.join(ROOT, src), os.path.join(W, "inputs", task + "_720p"), BOARD_SIZE, 3)
    for key, entry in sorted(res["configs"].items(), key=lambda kv: (models.index(kv[1]["model"]), precs.index(kv[1]["precision"]))):
        task = entry["task"]
        if task not in res["inputs"]:
            continue
        n_frames = len(glob.glob(os.path.join(timing_inputs[task], "*")))
        repeat = max(1, -(-8 // max(n_frames, 1)))   # at least 8 frames (focus: 2 views x 4)
        time_config(key, entry, timing_inputs[task], repeat, "128", TIME_SIZE)
        if entry.get("gen_720p"):  # 3 frames or more (focus: 2 views x 2), the first skipped
            n720 = len(glob.glob(os.path.join(W, "inputs", task + "_720p", "*")))
            time_config(key, entry, os.path.join(W, "inputs", task + "_720p"), max(1, -(-3 // max(n720, 1))), "720p",
                        BOARD_SIZE)
    time_baselines(res)
    res["load"]["timing_end"] = loadavg()
    res["stage_b_s"] = time.time() - tb

    log("== scores of the baselines and of the inputs")
    for b, e in res["baselines"].items():
        if "outputs" in e:
            e["score"] = score(b, os.path.join(ROOT, e["outputs"], "*.exr"), e["task"], "baseline_" + b)
    res["inputs_score"] = {task: score("input", TASKS[task]["eval"], task, "input_" + task, planes=False)
                           for task in res["inputs"]}

    log("== C: cost model of every board at 1280x720")
    tc = time.time()
    cost_models(res, models, precs)
    res["stage_c_s"] = time.time() - tc
    res["total_s"] = time.time() - T0
    res["cpu_s"] = CPU["s"]
    save_json(RESULTS, res)
    log(f"== measured in {res['total_s']:.0f} s: {os.path.relpath(RESULTS, ROOT)}")


if __name__ == "__main__":
    main()
