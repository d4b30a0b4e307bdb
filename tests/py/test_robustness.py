"""Hostile and broken input, end to end (issue 8).

Every CLI command (info, run, calibrate, debug, compile, compare, baseline)
meets every class of bad input: a missing file, an unreadable one, a
truncated one, a file of the wrong kind, a model with an unsupported
operator, EXR frames lacking a bound layer or of the wrong size or pixel
type, a .fvq made for another model, an output that cannot be written and a
full disk.  Each must end with one line on stderr naming the file and the
problem, a non-zero exit (not a signal), no sanitizer report, nothing new
where the output goes (no partial file, no temporary) and an existing output
byte for byte as it was.

How the hard cases are made (we run as root, so permissions do not bite):
  unreadable  (a) a directory where the file should be; (b) mode 000 with the
              command run as `nobody` (setuid in the child); (c) a FIFO with a
              writer that sends garbage and closes.  A FIFO nobody writes to
              blocks open() forever, as for cat: not tested.
  full disk   (a) RLIMIT_FSIZE below the output's size, SIGXFSZ ignored, so
              write() fails with EFBIG; (b) a 256 KiB tmpfs filled up, so
              writes fail with ENOSPC (when mount is permitted).

Then numerics: frames with NaN, +-Inf, negative radiance, values far above
the calibrated range and denormals through fp32, the int8 reference and the
generated int8 code; valgrind memcheck on the generated runner and on fovea
run; stack usage of the generated model and every runtime kernel; UBSan
(-fno-sanitize-recover) through generated int8 code on the hard cases.

Tests named KNOWN_* check something that is broken today (docs/robustness.md
says what and where): fvtest prints them as [  KNOWN   ] and does not count
them until the bug is fixed, when they pass."""
import functools
import glob
import hashlib
import os
import re
import resource
import shutil
import signal
import stat
import subprocess
import sys
import tempfile
import threading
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
MODELS = os.path.join(ROOT, "models")
DENOISE = os.path.join(ROOT, "tests", "data", "denoise", "seq_09001")
FOCUS = os.path.join(ROOT, "tests", "data", "focus")
TMP = tempfile.mkdtemp(prefix="fovea-robustness-")
os.chmod(TMP, 0o755)  # the `nobody` runs must reach it
SIZE = 32
STACK_CEILING = 64 * 1024   # bytes: no function of the target code may use more


def fovea(*args, preexec=None, timeout=300, binary=None):
    return subprocess.run([binary or FOVEA, *args], capture_output=True, text=True, errors="replace",
                          preexec_fn=preexec, timeout=timeout)


def sh(cmd, env=None, **kw):
    r = subprocess.run(cmd, capture_output=True, text=True, errors="replace", env=env, **kw)
    assert r.returncode == 0, f"{cmd if isinstance(cmd, str) else ' '.join(cmd)}: {(r.stderr or r.stdout).strip()[-3000:]}"
    return r.stdout


# --- fixtures -----------------------------------------------------------------------------

def read_exr(path):
    import OpenImageIO as oiio  # an independent reader, not the project's
    inp = oiio.ImageInput.open(path)
    spec = inp.spec()
    data = inp.read_image(format="float")
    attrs = {a.name: a.value for a in spec.extra_attribs if isinstance(a.value, float)}
    inp.close()
    return {n: data[:, :, i].copy() for i, n in enumerate(spec.channelnames)}, attrs


def write_exr(path, channels, attrs=None, fmt="float", compression="zip"):
    import OpenImageIO as oiio
    names = list(channels)
    h, w = channels[names[0]].shape
    spec = oiio.ImageSpec(w, h, len(names), fmt)
    spec.channelnames = tuple(names)
    spec.attribute("compression", compression)
    for k, v in (attrs or {}).items():
        spec.attribute(k, float(v))
    px = np.ascontiguousarray(np.stack([channels[n] for n in names], axis=-1))
    if fmt == "uint":
        px = np.clip(px * 1000, 0, 2**31).astype(np.uint32)
    o = oiio.ImageOutput.create(path)
    assert o.open(path, spec), oiio.geterror()
    assert o.write_image(px), o.geterror()
    o.close()


def crop(ch, size=SIZE, y0=40, x0=40):
    return {k: v[y0:y0 + size, x0:x0 + size].copy() for k, v in ch.items()}


_cache = {}


def env():
    """Frames (32x32 crops of the fixtures), calibrated .fvq files and good
    outputs of every command, made once."""
    if _cache:
        return _cache
    e = _cache
    seq = os.path.join(TMP, "seq")
    os.makedirs(seq)
    e["src"] = []
    for i, f in enumerate(sorted(glob.glob(os.path.join(DENOISE, "*.exr")))[:2]):
        ch, attrs = read_exr(f)
        c = crop(ch)
        e["src"].append((c, attrs))
        write_exr(os.path.join(seq, f"frame_{i:03d}.exr"), c, attrs)
    e["frames"] = os.path.join(seq, "*.exr")
    # copies taken once: the zoo may be re-exported while this runs, and each .fvq
    # is tied to the exact bytes of its model
    for name in ["rdae8", "rdae16", "deepfocus"]:
        e[name] = os.path.join(TMP, "models", name + ".onnx")
        os.makedirs(os.path.dirname(e[name]), exist_ok=True)
        shutil.copyfile(os.path.join(MODELS, name + ".onnx"), e[name])
    e["model"] = e["rdae8"]
    e["q"] = os.path.join(TMP, "rdae8.fvq")
    sh([FOVEA, "calibrate", e["model"], "--frames", e["frames"], "-o", e["q"]])
    focus = os.path.join(TMP, "focus")
    os.makedirs(focus)
    ch, attrs = read_exr(sorted(glob.glob(os.path.join(FOCUS, "*.exr")))[0])
    write_exr(os.path.join(focus, "view_000.exr"), crop(ch), attrs)
    e["q_deepfocus"] = os.path.join(TMP, "deepfocus.fvq")
    sh([FOVEA, "calibrate", e["deepfocus"], "--frames", os.path.join(focus, "*.exr"),
        "-o", e["q_deepfocus"]])
    e["q16"] = os.path.join(TMP, "rdae16.fvq")
    sh([FOVEA, "calibrate", e["rdae16"], "--frames", e["frames"], "-o", e["q16"]])
    # npy inputs of one frame, for run --input
    e["npy"] = {}
    c = e["src"][0][0]
    for name, chans in [("color", ["color.R", "color.G", "color.B"]), ("albedo", ["albedo.R", "albedo.G", "albedo.B"]),
                        ("normal", ["normal.X", "normal.Y", "normal.Z"]), ("depth", ["depth.Z"]),
                        ("roughness", ["roughness.Y"])]:
        p = os.path.join(TMP, "npy", name + ".npy")
        os.makedirs(os.path.dirname(p), exist_ok=True)
        np.save(p, np.stack([c[k] for k in chans])[None].astype(np.float32))
        e["npy"][name] = p
    # good outputs, copied in place before a failing command to check they stay as they were
    good = os.path.join(TMP, "good")
    os.makedirs(good)
    for cmd in COMMANDS:
        out = os.path.join(good, cmd)
        args = argv(cmd, out=out)
        if cmd in OUTPUT_KIND:
            sh([FOVEA, *args])
    return e


# --- the commands and their default (good) arguments --------------------------------------

COMMANDS = ["info", "run", "run_npy", "calibrate", "debug", "compile", "compare", "baseline"]
# what each writes: a directory, a file, or nothing (stdout)
OUTPUT_KIND = {"run": "dir", "run_npy": "dir", "calibrate": "file", "compile": "dir", "compare": "file", "baseline": "dir"}


def argv(cmd, out=None, model=None, frames=None, q=None, npy=None):
    e = _cache
    model = model or e["model"]
    frames = frames or e["frames"]
    q = q or e["q"]
    if cmd == "info":
        return ["info", model, "--size", f"{SIZE}x{SIZE}"]
    if cmd == "run":
        return ["run", model, "--precision", "int8", "--qparams", q, "--frames", frames, "--out", out]
    if cmd == "run_npy":
        ins = dict(e["npy"], **(npy or {}))
        return ["run", model, "--precision", "fp32", *sum((["--input", f"{k}={v}"] for k, v in ins.items()), []),
                "--out", out]
    if cmd == "calibrate":
        return ["calibrate", model, "--frames", frames, "-o", out]
    if cmd == "debug":
        return ["debug", model, "--qparams", q, "--frames", frames]
    if cmd == "compile":
        return ["compile", model, "--precision", "int8", "--qparams", q, "--size", f"{SIZE}x{SIZE}", "-o", out]
    if cmd == "compare":
        return ["compare", "--frames", frames, "--reference", frames, "--csv", out]
    if cmd == "baseline":
        return ["baseline", "atrous", "--frames", frames, "--out", out]
    raise ValueError(cmd)


def snapshot(path):
    """Every file under path (or path itself) -> its SHA-256; None if absent."""
    if not os.path.lexists(path):
        return None
    if not os.path.isdir(path):
        return {"": hashlib.sha256(open(path, "rb").read()).hexdigest()}
    snap = {}
    for dirpath, dirs, files in os.walk(path):
        for f in files:
            p = os.path.join(dirpath, f)
            snap[os.path.relpath(p, path)] = hashlib.sha256(open(p, "rb").read()).hexdigest() if os.path.isfile(p) else "?"
        for d in dirs:
            snap[os.path.relpath(os.path.join(dirpath, d), path) + "/"] = "dir"
    return snap


def temporaries(directory):
    return [f for f in os.listdir(directory) if ".tmp" in f] if os.path.isdir(directory) else []


def check_failure(r, names, what, problem=None):
    """Problems with a failing command's result (an empty list when it failed cleanly)."""
    out = []
    if r.returncode == 0:
        return [f"{what}: exit 0 (expected a failure); stderr {r.stderr.strip()[-300:]!r}"]
    if r.returncode < 0:
        out.append(f"{what}: killed by signal {-r.returncode}")
    if "Sanitizer" in r.stderr or "runtime error" in r.stderr:
        out.append(f"{what}: sanitizer report: {r.stderr.strip()[-600:]}")
    lines = [l for l in r.stderr.splitlines() if l.strip()]
    if len(lines) != 1:
        out.append(f"{what}: {len(lines)} lines on stderr: {r.stderr.strip()[-600:]!r}")
    msg = lines[-1] if lines else ""
    for n in names:
        if n not in msg:
            out.append(f"{what}: message does not name {n!r}: {msg!r}")
    if problem and not re.search(problem, msg, re.I):
        out.append(f"{what}: message does not say /{problem}/: {msg!r}")
    return out


def complete_exr(path):
    try:
        read_exr(path)
        return True
    except Exception:
        return False


def run_case(cmd, what, names, problem=None, preexec=None, existing=True, out=None, earlier_frames_ok=False, **kw):
    """Runs cmd with one bad input -- over a copy of a good earlier output, and
    where there is none -- and returns the problems found.  With
    earlier_frames_ok, frames before the bad one may have been written (run and
    baseline write each frame as it is done, each file atomically): such files
    must be complete frames."""
    probs = []
    for with_existing in ([True, False] if existing and out is None and cmd in OUTPUT_KIND else [out is not None]):
        case = tempfile.mkdtemp(dir=TMP, prefix=cmd + "_")
        os.chmod(case, 0o777)
        target = out or os.path.join(case, "out" + (".fvq" if cmd == "calibrate" else ".csv" if cmd == "compare" else ""))
        if with_existing and out is None:
            src = os.path.join(TMP, "good", cmd)
            (shutil.copytree if os.path.isdir(src) else shutil.copy2)(src, target)
            if preexec is as_nobody:  # the copy must be writable by nobody
                for p in [target] + (glob.glob(os.path.join(target, "**"), recursive=True) if os.path.isdir(target) else []):
                    os.chmod(p, 0o777 if os.path.isdir(p) else 0o666)
        before = snapshot(target) if cmd in OUTPUT_KIND else None
        a = argv(cmd, out=target, **kw)
        label = f"{cmd} [{what}{', existing output' if with_existing else ''}]"
        try:
            r = fovea(*a, preexec=preexec, timeout=120)
        except subprocess.TimeoutExpired:
            probs.append(f"{label}: still running after 120 s")
            continue
        probs += check_failure(r, [n.replace("{out}", os.path.basename(target)) for n in names], label, problem)
        if cmd in OUTPUT_KIND:
            after = snapshot(target)
            changed = sorted(k for k in set(before or {}) | set(after or {}) if (before or {}).get(k) != (after or {}).get(k))
            if earlier_frames_ok:
                changed = [k for k in changed if not (k.endswith(".exr") and complete_exr(os.path.join(target, k)))]
            if before is None and after is not None and changed:
                probs.append(f"{label}: left output behind: {changed[:6]}")
            if before is not None and changed:
                probs.append(f"{label}: existing output changed: {changed[:6]}")
            parent = os.path.dirname(target)
            if temporaries(parent) or temporaries(target):
                probs.append(f"{label}: temporaries left: {temporaries(parent) + temporaries(target)}")
    return probs


def report(probs):
    assert not probs, f"{len(probs)} problem(s):\n  " + "\n  ".join(probs)


MODEL_CMDS = ["info", "run", "run_npy", "calibrate", "debug", "compile"]
FRAME_CMDS = ["run", "calibrate", "debug", "compare", "baseline"]
QPARAM_CMDS = ["run", "debug", "compile"]


def bad_file(name, data):
    p = os.path.join(TMP, "bad", name)
    os.makedirs(os.path.dirname(p), exist_ok=True)
    if os.path.isdir(p):
        shutil.rmtree(p)
    with open(p, "wb") as f:
        f.write(data)
    return p


def frames_dir(name, frames):
    """A sequence directory of (channels, attrs) frames; returns its glob."""
    d = os.path.join(TMP, "frames", name)
    os.makedirs(d)
    for i, fr in enumerate(frames):
        if isinstance(fr, bytes):
            open(os.path.join(d, f"frame_{i:03d}.exr"), "wb").write(fr)
        elif fr is None:
            os.mkdir(os.path.join(d, f"frame_{i:03d}.exr"))
        else:
            ch, attrs, kw = fr if len(fr) == 3 else (*fr, {})
            write_exr(os.path.join(d, f"frame_{i:03d}.exr"), ch, attrs, **kw)
    return os.path.join(d, "*.exr")


# --- the bad input classes ------------------------------------------------------------------

@test
def missing_files():
    e = env()
    probs = []
    gone = os.path.join(TMP, "no_such_dir", "missing.onnx")
    for cmd in MODEL_CMDS:
        probs += run_case(cmd, "missing model", ["missing.onnx"], "no such file|cannot open", model=gone)
    pattern = os.path.join(TMP, "no_such_dir", "nothing_*.exr")
    for cmd in FRAME_CMDS:
        probs += run_case(cmd, "no frames match", ["nothing_*.exr"], "no .*match", frames=pattern)
    for cmd in QPARAM_CMDS:
        probs += run_case(cmd, "missing .fvq", ["missing.fvq"], "no such file|cannot open",
                          q=os.path.join(TMP, "missing.fvq"))
    probs += run_case("run_npy", "missing .npy", ["missing.npy"], "no such file|cannot open",
                      npy={"depth": os.path.join(TMP, "missing.npy")})
    report(probs)


def as_nobody():
    os.setgid(65534)
    os.setuid(65534)


class FifoWriter:
    """A FIFO at path; the first reader to open it gets data, then end of file."""

    def __init__(self, path, data):
        self.path, self.data, self.stop = path, data, False
        if os.path.lexists(path):
            os.remove(path)
        os.mkfifo(path)
        self.t = threading.Thread(target=self.once, daemon=True)
        self.t.start()

    def once(self):
        while not self.stop:
            try:
                fd = os.open(self.path, os.O_WRONLY | os.O_NONBLOCK)
            except OSError:  # no reader yet (ENXIO)
                time.sleep(0.005)
                continue
            try:
                os.set_blocking(fd, True)
                os.write(fd, self.data)
            except OSError:
                pass
            os.close(fd)
            return

    def close(self):
        self.stop = True
        self.t.join(1)
        os.remove(self.path)


@test
def unreadable_files():
    """(a) a directory in place of the file; (b) mode 000, run as nobody; (c) a FIFO."""
    e = env()
    probs = []
    # (a) directories
    d = os.path.join(TMP, "dirs")
    for name in ["model.onnx", "q.fvq", "x.npy"]:
        os.makedirs(os.path.join(d, name))
    for cmd in MODEL_CMDS:
        probs += run_case(cmd, "model is a directory", ["model.onnx"], "directory|regular|cannot", model=os.path.join(d, "model.onnx"))
    for cmd in QPARAM_CMDS:
        probs += run_case(cmd, ".fvq is a directory", ["q.fvq"], "directory|regular|cannot", q=os.path.join(d, "q.fvq"))
    probs += run_case("run_npy", ".npy is a directory", ["x.npy"], "directory|regular|cannot",
                      npy={"depth": os.path.join(d, "x.npy")})
    mixed = frames_dir("dir_among_frames", [e["src"][0], None])
    for cmd in FRAME_CMDS:
        probs += run_case(cmd, "a frame is a directory", ["frame_001.exr"], "directory|regular|cannot", frames=mixed,
                          earlier_frames_ok=True)
    # (b) mode 000, as nobody
    locked = os.path.join(TMP, "locked")
    os.makedirs(locked)
    os.chmod(locked, 0o755)
    files = {}
    for name, src in [("model.onnx", e["model"]), ("q.fvq", e["q"]), ("x.npy", e["npy"]["depth"])]:
        files[name] = os.path.join(locked, name)
        shutil.copy(src, files[name])
        os.chmod(files[name], 0)
    seq = os.path.join(locked, "seq")
    os.makedirs(seq)
    for f in glob.glob(e["frames"]):
        shutil.copy(f, seq)
        os.chmod(os.path.join(seq, os.path.basename(f)), 0o644)
    os.chmod(os.path.join(seq, "frame_001.exr"), 0)
    q_ok = os.path.join(locked, "ok.fvq")
    shutil.copy(e["q"], q_ok)
    os.chmod(q_ok, 0o644)
    drop = as_nobody if os.geteuid() == 0 else None  # not root: mode 000 already bites
    probe = subprocess.run(["cat", files["model.onnx"]], preexec_fn=drop, capture_output=True)
    if probe.returncode == 0:
        fvtest.skipped("model mode 000: readable as nobody here, case (b) not run", missing_tool=False)
    else:
        for cmd in MODEL_CMDS:
            probs += run_case(cmd, "model mode 000", ["model.onnx"], "permission", model=files["model.onnx"],
                              preexec=drop, q=q_ok)
        for cmd in QPARAM_CMDS:
            probs += run_case(cmd, ".fvq mode 000", ["q.fvq"], "permission", q=files["q.fvq"], preexec=drop)
        probs += run_case("run_npy", ".npy mode 000", ["x.npy"], "permission", npy={"depth": files["x.npy"]},
                          preexec=drop)
        for cmd in FRAME_CMDS:
            probs += run_case(cmd, "frame mode 000", ["frame_001.exr"], "permission|cannot|access",
                              frames=os.path.join(seq, "*.exr"), preexec=drop, q=q_ok, earlier_frames_ok=True)
    # (c) FIFOs whose writer sends garbage
    fifo_dir = os.path.join(TMP, "fifo")
    os.makedirs(fifo_dir)
    for name, cmds, kw in [("model.onnx", ["info", "compile"], lambda p: {"model": p}),
                           ("q.fvq", ["run"], lambda p: {"q": p}),
                           ("x.npy", ["run_npy"], lambda p: {"npy": {"depth": p}})]:
        p = os.path.join(fifo_dir, name)
        for cmd in cmds:
            w = FifoWriter(p, b"\x08\x07garbage" * 100)
            try:
                probs += run_case(cmd, "FIFO of garbage", [name], None, existing=False, **kw(p))
            finally:
                w.close()
    report(probs)


@test
def truncated_files():
    e = env()
    probs = []
    model = open(e["model"], "rb").read()
    for cut in [len(model) // 2, len(model) - 3]:
        p = bad_file("cut.onnx", model[:cut])
        for cmd in MODEL_CMDS:
            probs += run_case(cmd, f"model cut at {cut}", ["cut.onnx"], "truncated|not a valid|corrupt|malformed", model=p)
    frame = open(glob.glob(e["frames"])[1], "rb").read()
    for cut in [len(frame) // 2, 300]:
        pat = frames_dir(f"cut_{cut}", [e["src"][0], frame[:cut]])
        for cmd in FRAME_CMDS:
            probs += run_case(cmd, f"frame cut at {cut}", ["frame_001.exr"], None, frames=pat, earlier_frames_ok=True)
    q = open(e["q"], "rb").read()
    for name, data in [("cut.fvq", q[:len(q) // 2]), ("noend.fvq", q.replace(b"\nend\n", b"\n"))]:
        p = bad_file(name, data)
        for cmd in QPARAM_CMDS:
            probs += run_case(cmd, f"{name}", [name], "truncated|no .end|bad range|unknown line", q=p)
    npy = open(e["npy"]["depth"], "rb").read()
    for cut in [len(npy) - 4, 60, 9]:
        p = bad_file("cut.npy", npy[:cut])
        probs += run_case("run_npy", f".npy cut at {cut}", ["cut.npy"], "truncated|not a .npy|header|holds",
                          npy={"depth": p})
    report(probs)


@test
def files_of_the_wrong_kind():
    e = env()
    probs = []
    exr = open(glob.glob(e["frames"])[0], "rb").read()
    p = bad_file("frame_as.onnx", exr)
    for cmd in MODEL_CMDS:
        probs += run_case(cmd, "an EXR as the model", ["frame_as.onnx"], "not a valid ONNX|not an ONNX", model=p)
    pat = frames_dir("onnx_as_frame", [e["src"][0], open(e["model"], "rb").read()])
    for cmd in FRAME_CMDS:
        probs += run_case(cmd, "an ONNX file as a frame", ["frame_001.exr"], None, frames=pat, earlier_frames_ok=True)
    p = bad_file("npy_as.fvq", open(e["npy"]["depth"], "rb").read())
    for cmd in QPARAM_CMDS:
        probs += run_case(cmd, "a .npy as the .fvq", ["npy_as.fvq"], "not a Fovea quantization file|line too long", q=p)
    p = bad_file("fvq_as.npy", open(e["q"], "rb").read())
    probs += run_case("run_npy", "a .fvq as .npy", ["fvq_as.npy"], "not a .npy", npy={"depth": p})
    report(probs)


def unsupported_model():  # Erf: not in codegen/ops.def (Softmax, the old example, now is)
    import onnx
    from onnx import TensorProto, helper
    x = helper.make_tensor_value_info("color", TensorProto.FLOAT, [1, 3, "height", "width"])
    y = helper.make_tensor_value_info("color_out", TensorProto.FLOAT, [1, 3, "height", "width"])
    g = helper.make_graph([helper.make_node("Relu", ["color"], ["r"], name="relu"),
                           helper.make_node("Erf", ["r"], ["color_out"], name="the_erf")],
                          "g", [x], [y])
    m = helper.make_model(g, opset_imports=[helper.make_opsetid("", 13)])
    for k, v in [("fovea.bind.color", "color.R,color.G,color.B"), ("fovea.bind.color_out", "color.R,color.G,color.B")]:
        p = m.metadata_props.add()
        p.key, p.value = k, v
    return bad_file("erf.onnx", m.SerializeToString())


@test
def unsupported_operator():
    env()
    p = unsupported_model()
    probs = []
    for cmd in MODEL_CMDS:
        probs += run_case(cmd, "Erf", ["erf.onnx", "Erf", "the_erf"], "not supported", model=p)
    report(probs)


@test
def exr_frames_lacking_a_layer_of_the_wrong_size_or_type():
    e = env()
    probs = []
    c0, a0 = e["src"][0]
    c1, a1 = e["src"][1]

    def without(ch, *names):
        return {k: v for k, v in ch.items() if k not in names}
    # a bound layer missing from the second frame (the first has it)
    pat = frames_dir("no_roughness", [(c0, a0), (without(c1, "roughness.Y"), a1)])
    for cmd in ["run", "calibrate", "debug"]:
        probs += run_case(cmd, "no roughness.Y", ["frame_001.exr", "roughness.Y"], "no channel", frames=pat,
                          earlier_frames_ok=True)
    pat = frames_dir("no_albedo", [(c0, a0), (without(c1, "albedo.R", "albedo.G", "albedo.B"), a1)])
    probs += run_case("baseline", "no albedo", ["frame_001.exr", "albedo"], None, frames=pat, earlier_frames_ok=True)
    pat = frames_dir("no_reference", [(c0, a0), (without(c1, "reference.R", "reference.G", "reference.B"), a1)])
    probs += run_case("compare", "no reference", ["frame_001.exr", "reference"], None, frames=pat)
    # a frame of another size in the sequence
    big = {k: np.tile(v, (2, 2)) for k, v in c1.items()}
    pat = frames_dir("size_change", [(c0, a0), (big, a1)])
    for cmd in ["run", "calibrate", "debug"]:
        probs += run_case(cmd, "second frame 64x64", ["frame_001.exr"], "64", frames=pat, earlier_frames_ok=True)
    for cmd in ["compare", "baseline"]:  # per-frame maths: another size may be fine, but not a crash
        out = os.path.join(TMP, f"size_change_{cmd}")
        r = fovea(*argv(cmd, out=out + (".csv" if cmd == "compare" else ""), frames=pat))
        if r.returncode:
            probs += check_failure(r, ["frame_001.exr"], f"{cmd} [second frame 64x64]")
    # DWAA: refused as unsupported (docs/frame-format.md)
    pat = frames_dir("dwaa", [(c0, a0, {"fmt": "half", "compression": "dwaa"})])
    for cmd in FRAME_CMDS:
        probs += run_case(cmd, "DWAA compression", ["frame_000.exr"], "DWA|not.*implemented|unsupported", frames=pat)
    # pixel types: half and uint channels are converted to float32 (docs/frame-format.md): they run
    for fmt in ["half", "uint"]:
        pat = frames_dir(f"pixels_{fmt}", [(c0, a0, {"fmt": fmt})])
        out = os.path.join(TMP, f"out_pixels_{fmt}")
        r = fovea(*argv("run", out=out, frames=pat))
        if r.returncode:
            probs.append(f"run [{fmt} channels]: {r.stderr.strip()}")
        else:
            got, _ = read_exr(os.path.join(out, "frame_000.exr"))
            if not all(np.all(np.isfinite(v)) for v in got.values()):
                probs.append(f"run [{fmt} channels]: output not finite")
    report(probs)


@test
def a_first_frame_of_a_size_the_model_cannot_take_is_named():
    """A 12x12 frame for rdae8 (size multiple 16: a 24x24 frame runs padded to
    32x32, tests/py/test_anysize.py): the message names the frame and its size,
    then the model's minimum ("frame is 12x12, below the model's minimum of
    16x16"); it used to name only the model."""
    e = env()
    c0, a0 = e["src"][0]
    pat = frames_dir("size_12", [(crop(c0, 12, 0, 0), a0)])
    probs = []
    for cmd in ["run", "calibrate", "debug"]:
        probs += run_case(cmd, "12x12 frame", ["frame_000.exr", "12x12"], "minimum of 16x16", frames=pat)
    report(probs)


@test
def run_refuses_frames_whose_outputs_would_collide():
    """fovea run --frames 'root/*/*.exr' over two sequences whose frames share
    names would write both to OUT/frame_000.exr, the second silently replacing
    the first (it did, with exit 0).  Refused before anything is written, as
    fovea baseline does ("... both would write frame_000.exr"); .npy frame
    directories of one name likewise."""
    e = env()
    root = os.path.join(TMP, "collide")
    for s in ["a", "b"]:
        os.makedirs(os.path.join(root, s))
        shutil.copy(glob.glob(e["frames"])[0], os.path.join(root, s, "frame_000.exr"))
    probs = run_case("run", "two sequences, one frame name", ["frame_000.exr"], "both|twice|collide|same",
                     frames=os.path.join(root, "*", "*.exr"))
    # .npy frame directories (DIR/<frame>/<output>.npy) of one name in two sequences
    for s in ["a", "b"]:
        d = os.path.join(root, "npy", s, "f0")
        os.makedirs(d)
        for k, v in e["npy"].items():
            shutil.copy(v, os.path.join(d, k + ".npy"))
    probs += run_case("run", "two .npy sequences, one frame name", ["f0"], "both|twice|collide|same",
                      frames=os.path.join(root, "npy", "*", "*"))
    report(probs)


@test
def qparams_made_for_another_model():
    e = env()
    probs = []
    for cmd in QPARAM_CMDS:
        probs += run_case(cmd, "deepfocus .fvq", ["deepfocus.fvq"], "another model", q=e["q_deepfocus"])
    # the same file without its sha256 line: rdae8 and rdae16 share every tensor name,
    # so only the hash tells them apart
    p = bad_file("nosha.fvq", b"".join(l for l in open(e["q"], "rb").readlines() if not l.startswith(b"sha256")))
    for cmd in QPARAM_CMDS:
        probs += run_case(cmd, ".fvq without sha256 on rdae16", ["nosha.fvq"], "sha256",
                          model=e["rdae16"], q=p)
    report(probs)


@test
def outputs_that_cannot_be_written():
    """A file where the output directory should be, a file as the parent of an
    output file, a directory in place of an output file."""
    env()
    probs = []
    blocker = bad_file("blocker", b"not a directory\n")
    keep = snapshot(blocker)
    for cmd in ["run", "run_npy", "compile", "baseline"]:
        probs += run_case(cmd, "output dir is a file", ["blocker"], "not a directory|cannot create", out=blocker)
    for cmd in ["calibrate", "compare"]:
        probs += run_case(cmd, "output's parent is a file", ["blocker"], "not a directory|cannot create",
                          out=os.path.join(blocker, "x.out"))
    if snapshot(blocker) != keep:
        probs.append("the file in the way was changed")
    d = os.path.join(TMP, "a_directory.fvq")
    os.makedirs(d)
    for cmd in ["calibrate", "compare"]:
        probs += run_case(cmd, "output file is a directory", ["a_directory.fvq"], "directory|cannot", out=d)
    report(probs)


def fsize_limit(limit):
    def pre():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    return pre


# Output size at which each command's write fails: below its first file for
# run (EXR and .npy outputs of 32x32 frames are several KiB), calibrate and
# compare; compile's model.c is some 55 KiB and weights.c larger, so 60 KiB lets
# model.c through and stops at weights.c: the directory must not end up mixed.
FSIZE = {"run": 2048, "run_npy": 1024, "calibrate": 512, "compare": 64, "baseline": 2048, "compile": 60 * 1024}


@test
def full_disk_as_a_file_size_limit():
    """RLIMIT_FSIZE below the output size: write() fails with EFBIG."""
    env()
    probs = []
    for cmd, limit in FSIZE.items():
        probs += run_case(cmd, f"file size limit {limit}", ["{out}"], "write|too large|EFBIG|failed",
                          preexec=fsize_limit(limit))
    report(probs)


@test
def compile_leaves_no_mixed_directory_when_a_write_fails():
    """fovea compile wrote model.c, weights.c, ... one by one into DIR: when a
    later file failed, DIR held the new model.c beside the old weights.c, and
    `make -C DIR` built a model whose code and weights did not belong
    together.  Now it writes a sibling temporary directory and swaps it in.
    Checked by compiling rdae16 over an existing rdae8 output with
    RLIMIT_FSIZE between the sizes of model.c and weights.c."""
    e = env()
    # the sizes of this tree's rdae16 output, so the limit stays between them as the emitter changes
    sizes = os.path.join(TMP, "compile_sizes")
    sh([FOVEA, *argv("compile", out=sizes, model=e["rdae16"], q=e["q16"])])
    model_c, weights_c = (os.path.getsize(os.path.join(sizes, f)) for f in ("model.c", "weights.c"))
    assert model_c + 4096 < weights_c, (model_c, weights_c)
    limit = model_c + 4096
    report(run_case("compile", f"rdae16 over rdae8, file size limit {limit} (model.c {model_c}, weights.c {weights_c})",
                    ["weights.c"], "write|too large|failed", preexec=fsize_limit(limit), model=e["rdae16"], q=e["q16"]))


@test
def compile_replaces_an_earlier_output_whole():
    """A second compile replaces DIR whole: files of the earlier one it does
    not write (a stale kernel, `make -C DIR` products) are gone; through a
    symlink, the link stays and its target is replaced; a directory holding
    files that are not an earlier output is refused, untouched."""
    e = env()
    probs = []
    d = os.path.join(TMP, "recompile")
    sh([FOVEA, *argv("compile", out=d)])
    stale = os.path.join(d, "fovea", "kernels", "stale_kernel.c")
    open(stale, "w").write("/* from an earlier compile */\n")
    sh([FOVEA, *argv("compile", out=d, model=e["rdae16"], q=e["q16"])])
    if os.path.exists(stale):
        probs.append("a file of the earlier output survived the new compile")
    if "rdae16" not in open(os.path.join(d, "model.h")).readline():
        probs.append("model.h is not the new model's")
    link = os.path.join(TMP, "recompile_link")
    os.symlink(d, link)
    sh([FOVEA, *argv("compile", out=link)])
    if not os.path.islink(link) or "rdae8" not in open(os.path.join(d, "model.h")).readline():
        probs.append("compile through a symlink: the link was replaced or its target not updated")
    if temporaries(TMP):
        probs.append(f"temporaries left: {temporaries(TMP)}")
    foreign = os.path.join(TMP, "not_an_output")
    os.makedirs(foreign)
    open(os.path.join(foreign, "notes.txt"), "w").write("mine\n")
    before = snapshot(foreign)
    r = fovea(*argv("compile", out=foreign))
    probs += check_failure(r, ["not_an_output"], "compile [over a directory of other files]", "not replaced|other files")
    if snapshot(foreign) != before:
        probs.append("compile [over a directory of other files]: it changed")
    report(probs)


@test
def generated_runner_full_disk_keeps_the_existing_output():
    """model_run (the generated runner) over an earlier output with
    RLIMIT_FSIZE below one output file: exit 1 with one line naming the file,
    the old output byte for byte as it was, no partial or temporary file."""
    e = env()
    runner = generated("plain")
    frames = os.path.join(TMP, "mr_frames")
    c = e["src"][0][0]
    npy_frame(os.path.join(frames, "f0"), {n: np.stack([c[k] for k in ch])[None] for n, ch in
              [("color", ["color.R", "color.G", "color.B"]), ("albedo", ["albedo.R", "albedo.G", "albedo.B"]),
               ("normal", ["normal.X", "normal.Y", "normal.Z"]), ("depth", ["depth.Z"]), ("roughness", ["roughness.Y"])]})
    out = os.path.join(TMP, "mr_out")
    sh([runner, "--frames", os.path.join(frames, "*"), "--out", out])
    before = snapshot(out)
    r = subprocess.run([runner, "--frames", os.path.join(frames, "*"), "--out", out], capture_output=True, text=True,
                       errors="replace", preexec_fn=fsize_limit(1024))
    probs = check_failure(r, ["color_out.npy"], "model_run [file size limit 1024]", "write|too large")
    if snapshot(out) != before:
        probs.append(f"model_run: existing output changed: {snapshot(out)} vs {before}")
    report(probs)


@test
def full_disk_as_a_full_tmpfs():
    """A 4 MiB tmpfs holding the existing outputs (compile's is 1.5 MiB), then
    filled: ENOSPC."""
    env()
    mnt = os.path.join(TMP, "tmpfs")
    os.makedirs(mnt)
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=4m", "tmpfs", mnt], capture_output=True, text=True)
    if r.returncode:
        print(f"  (cannot mount a tmpfs here: {r.stderr.strip()}; only RLIMIT_FSIZE is tested)")
        return
    probs = []
    try:
        for cmd in ["run", "run_npy", "calibrate", "compare", "baseline", "compile"]:
            target = os.path.join(mnt, cmd + ("_out.fvq" if cmd == "calibrate" else "_out.csv" if cmd == "compare" else "_out"))
            src = os.path.join(TMP, "good", cmd)
            (shutil.copytree if os.path.isdir(src) else shutil.copy2)(src, target)
            filler = os.path.join(mnt, "filler")
            with open(filler, "wb", buffering=0) as f:  # fill to the last byte
                for chunk in [65536, 4096, 1]:
                    try:
                        while f.write(b"\0" * chunk):
                            pass
                    except OSError:
                        pass
            probs += run_case(cmd, "full tmpfs", ["{out}"], "space|write|failed", out=target)
            before = snapshot(os.path.join(TMP, "good", cmd))
            if snapshot(target) != before:
                probs.append(f"{cmd} [full tmpfs]: existing output changed")
            os.remove(filler)
    finally:
        subprocess.run(["umount", "-l", mnt])
    report(probs)


# --- extreme values -----------------------------------------------------------------------

def npy_frame(d, tensors):
    os.makedirs(d, exist_ok=True)
    for k, v in tensors.items():
        np.save(os.path.join(d, k + ".npy"), np.ascontiguousarray(v, dtype=np.float32))


def extreme_sequences():
    """One sequence per class of extreme input, as .npy frames: the extreme
    frame, then two ordinary ones, so the recurrent state carries it."""
    e = env()
    c = e["src"][0][0]
    base = {n: np.stack([c[k] for k in ch])[None].astype(np.float32) for n, ch in
            [("color", ["color.R", "color.G", "color.B"]), ("albedo", ["albedo.R", "albedo.G", "albedo.B"]),
             ("normal", ["normal.X", "normal.Y", "normal.Z"]), ("depth", ["depth.Z"]), ("roughness", ["roughness.Y"])]}
    hi = float(base["color"].max())

    def nan(t):
        for k in t:
            t[k][..., ::3, ::5] = np.nan

    def pinf(t):
        for k in t:
            t[k][..., ::4, ::3] = np.inf

    def ninf(t):
        for k in t:
            t[k][..., 1::4, ::3] = -np.inf

    def negative(t):
        t["color"] *= -3.0
        t["albedo"] *= -1.0

    def firefly(t):  # far above the calibrated range: fireflies at 10^6 x the frame's peak, depth 1e30 (sky)
        t["color"][..., ::2, ::2] = hi * 1e6
        t["depth"][..., ::3, :] = 1e30

    def out_of_domain(t):  # values no renderer should write: albedo 1e9, roughness 1e6, colour near FLT_MAX
        t["albedo"][..., ::5, ::5] = 1e9
        t["roughness"][...] = 1e6
        t["color"][..., ::7, ::7] = 3e38

    def denormal(t):
        for k in t:
            t[k][...] = np.float32(1e-42) if k != "normal" else np.float32(-1e-40)

    seqs = {}
    for name, fn in [("nan", nan), ("pinf", pinf), ("ninf", ninf), ("negative", negative), ("firefly", firefly),
                     ("out_of_domain", out_of_domain), ("denormal", denormal)]:
        d = os.path.join(TMP, "extreme", name)
        if not os.path.isdir(d):
            t = {k: v.copy() for k, v in base.items()}
            fn(t)
            npy_frame(os.path.join(d, "f0"), t)
            npy_frame(os.path.join(d, "f1"), base)
            npy_frame(os.path.join(d, "f2"), base)
        seqs[name] = d
    return seqs


def generated(tag, cflags_env=None, model=None, q=None, size=SIZE, target="model_run"):
    """fovea compile into TMP/gen_<tag> and build target with extra env (CFLAGS, BOARD_CFLAGS)."""
    e = env()
    d = os.path.join(TMP, "gen_" + tag)
    if not os.path.exists(os.path.join(d, target)):
        sh([FOVEA, "compile", model or e["model"], "--precision", "int8", "--qparams", q or e["q"], "--board", "host",
            "--size", f"{size}x{size}", "-o", d])
        sh(["make", "-s", "-C", d, target], env=dict(os.environ, **(cflags_env or {})))
    return os.path.join(d, target)


def nonfinite(out_dir):
    """output file (frame/name) -> count of NaN/Inf values."""
    bad = {}
    for f in sorted(glob.glob(os.path.join(out_dir, "*", "*.npy"))):
        n = int(np.count_nonzero(~np.isfinite(np.load(f))))
        if n:
            bad[os.path.relpath(f, out_dir)] = n
    return bad


def int8_extremes(names):
    e = env()
    seqs = extreme_sequences()
    runner = generated("plain")
    probs = []
    for name in names:
        d = seqs[name]
        for tool, cmd in [("reference", [FOVEA, "run", e["model"], "--precision", "int8", "--qparams", e["q"]]),
                          ("generated", [runner])]:
            out = os.path.join(TMP, f"ext_{tool}_{name}")
            r = subprocess.run(cmd + ["--frames", os.path.join(d, "*"), "--out", out], capture_output=True, text=True)
            if r.returncode:
                probs.append(f"{name}: int8 {tool}: exit {r.returncode}: {r.stderr.strip()[-300:]}")
            elif nonfinite(out):
                probs.append(f"{name}: int8 {tool}: not finite: {nonfinite(out)}")
    return probs


@test
def extreme_inputs_int8_reference_and_generated_code_stay_finite():
    """docs/numerics.md: quantizing a float tensor sanitises first (NaN -> 0,
    +-Inf and out-of-range values clamp to the calibrated range).  So int8 --
    the integer reference and the generated code alike -- must run every
    extreme frame to completion with every output, recurrent state included,
    finite: negative radiance and albedo, fireflies at 10^6 x the peak, depth
    1e30, albedo 1e9, roughness 1e6, colour 3e38, denormals.  (NaN and +-Inf:
    the test below.)"""
    report(int8_extremes(["negative", "firefly", "out_of_domain", "denormal"]))


@test
def int8_output_stays_finite_for_inf_frames():
    """NaN, +Inf and -Inf in every input.  The int8 model's output stage (exp,
    remodulation by albedo + eps, the final ReLU) is float32 and reads the
    albedo graph input directly; graph inputs are clamped to +-1024 first
    (docs/numerics.md, "Graph inputs"), so an Inf albedo pixel no longer gives
    an Inf output pixel, in the integer reference and, bit for bit, in the
    generated code.  (It did before that rule.)"""
    report(int8_extremes(["nan", "pinf", "ninf"]))


def fp32_extremes(names):
    e = env()
    seqs = extreme_sequences()
    probs = []
    for name in names:
        d = seqs[name]
        out = os.path.join(TMP, f"ext_fp32_{name}")
        r = fovea("run", e["model"], "--precision", "fp32", "--frames", os.path.join(d, "*"), "--out", out)
        if r.returncode:
            probs.append(f"{name}: fp32: exit {r.returncode}: {r.stderr.strip()[-300:]}")
            continue
        bad = nonfinite(out)
        image = {k: v for k, v in bad.items() if k.endswith("color_out.npy")}
        if name in ("nan", "pinf", "ninf"):
            if image:
                probs.append(f"{name}: fp32: color_out not finite: {image}")
            elif bad:
                print(f"  fp32 {name}: the recurrent state holds NaN/Inf from then on (documented: the float path "
                      f"does not sanitise): {sum(bad.values())} values in {len(bad)} files")
        elif bad:
            probs.append(f"{name}: fp32: not finite: {bad}")
    return probs


@test
def extreme_inputs_fp32():
    """The float reference clamps graph inputs to +-1024 but keeps NaN (docs/numerics.md,
    "Graph inputs").  Checked: every extreme frame runs to
    completion; for negative radiance, fireflies at 10^6 x the peak with depth
    1e30, and denormals, every output and state is finite; for NaN and +-Inf
    the image output color_out stays finite (the model ends in a ReLU, which
    maps NaN to 0) while the recurrent state may hold NaN from then on --
    printed as the documented behaviour of the float path, not asserted."""
    report(fp32_extremes(["negative", "firefly", "denormal", "nan", "pinf", "ninf"]))


@test
def fp32_out_of_domain_inputs_overflow():
    """albedo 1e9, roughness 1e6 and colour 3e38 through the float reference:
    every output and state finite.  Without the graph-input clamp to +-1024
    (docs/numerics.md, "Graph inputs") the output was Inf where they are
    (remodulation by albedo, the roughness feature through the convolutions)
    and colour near FLT_MAX left the whole recurrent state NaN for the rest of
    the sequence; the float path -- the reference, and fp32/fp16 generated
    code -- now clamps them as int8 does."""
    report(fp32_extremes(["out_of_domain"]))


# --- the hard int8 cases under UBSan ----------------------------------------------------------

def accumulator_edge_model(bias3=4e4, name="edge"):
    """One Conv with K = in_c * k_h * k_w = 512 * 8 * 8 = 32768 taps, the most
    docs/numerics.md accepts: output channel 0 has every weight +1 (quantized
    +127), channel 1 every weight -1 (-127), channel 2 alternating, channel 3
    +1 with a bias (4e4 > 2^30 * s_in * s_w = 2^30 / (255 * 127)) that
    quantizes to the 2^30 clamp.  With the input range
    calibrated to [0, 1] (zero point -128) an all-ones frame gives x - zp = 255
    at every tap: the accumulator reaches 255 * 127 * 32768 + 2^30, just below
    2^31."""
    import onnx
    from onnx import TensorProto, helper, numpy_helper
    cin, k = 512, 8
    w = np.ones((4, cin, k, k), np.float32)
    w[1] = -1
    w[2].reshape(-1)[1::2] = -1
    b = np.array([0, 0, 0, bias3], np.float32)
    g = helper.make_graph(
        [helper.make_node("Conv", ["x", "w", "b"], ["y"], kernel_shape=[k, k], pads=[3, 3, 4, 4], name="edge_conv"),
         helper.make_node("Relu", ["y"], ["out"], name="relu")],
        "edge", [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, cin, 16, 16])],
        [helper.make_tensor_value_info("out", TensorProto.FLOAT, [1, 4, 16, 16])],
        initializer=[numpy_helper.from_array(w, "w"), numpy_helper.from_array(b, "b")])
    m = helper.make_model(g, opset_imports=[helper.make_opsetid("", 13)])
    p = os.path.join(TMP, name, name + ".onnx")
    os.makedirs(os.path.dirname(p), exist_ok=True)
    onnx.save(m, p)
    return p


UBSAN_ENV = {"CFLAGS": "-O1 -g -fsanitize=undefined,float-cast-overflow -fno-sanitize-recover=all",
             "LDFLAGS": "-fsanitize=undefined"}


def edge_case(bias3, name):
    """The accumulator-edge model calibrated on all-zero and all-ones frames,
    and its test frames; returns (model, qparams, frames glob)."""
    model = accumulator_edge_model(bias3, name)
    ed = os.path.dirname(model)
    calib = os.path.join(ed, "calib")
    npy_frame(os.path.join(calib, "lo"), {"x": np.zeros((1, 512, 16, 16))})
    npy_frame(os.path.join(calib, "hi"), {"x": np.ones((1, 512, 16, 16))})
    q = os.path.join(ed, name + ".fvq")
    sh([FOVEA, "calibrate", model, "--frames", os.path.join(calib, "*"), "-o", q])
    frames = os.path.join(ed, "frames")
    x = np.ones((1, 512, 16, 16), np.float32)
    specials = x.copy()
    specials[0, ::4] = np.nan
    specials[0, 1::4] = np.inf
    specials[0, 2::4] = -np.inf
    specials[0, 3::4] = 3e38
    for fname, v in [("a_ones", x), ("b_zero", 0 * x), ("c_minus", -x), ("d_specials", specials), ("e_huge", x * 1e30)]:
        npy_frame(os.path.join(frames, fname), {"x": v})
    return model, q, os.path.join(frames, "*")


def edge_run(bias3, name, env_=None):
    model, q, frames = edge_case(bias3, name)
    ed = os.path.dirname(model)
    ref = os.path.join(ed, "ref")
    sh([FOVEA, "run", model, "--precision", "int8", "--qparams", q, "--frames", frames, "--out", ref])
    probs = []
    try:
        runner = generated(name, env_, model=model, q=q, size=16)
    except AssertionError as ex:
        return [f"{name}: the generated code does not build: {str(ex)[-600:]}"]
    out = os.path.join(ed, "gen")
    r = subprocess.run([runner, "--frames", frames, "--out", out], capture_output=True, text=True)
    if r.returncode or "runtime error" in r.stderr:
        return [f"{name}: exit {r.returncode}: {r.stderr.strip()[-800:]}"]
    for f in sorted(glob.glob(os.path.join(out, "*", "out.npy"))):
        a, b = np.load(f), np.load(os.path.join(ref, os.path.relpath(f, out)))
        if not np.all(np.isfinite(a)):
            probs.append(f"{name} {os.path.relpath(f, out)}: not finite")
        if a.tobytes() != b.tobytes():
            probs.append(f"{name} {os.path.relpath(f, out)}: generated differs from the integer reference")
    top = np.load(os.path.join(out, "a_ones", "out.npy"))
    print(f"  {name}, all-ones frame: channel maxima {[float(top[0, c].max()) for c in range(4)]}")
    return probs


@test
def ubsan_generated_int8_on_the_hard_cases():
    """Generated int8 code built with -fsanitize=undefined,float-cast-overflow
    -fno-sanitize-recover=all (gcc): rdae8 on every extreme sequence, and the
    accumulator-edge Conv (K = 32768 taps, +-127 weights, bias at the 2^30
    clamp) on all-ones, all-zero, minus-ones, NaN/Inf/3e38 and 1e30 frames.
    No report, exit 0, output finite; the edge model's output equals the
    integer reference's (fovea run --precision int8) bit for bit."""
    env()
    probs = []
    runner = generated("ubsan", UBSAN_ENV)
    for name, d in extreme_sequences().items():
        out = os.path.join(TMP, f"ubsan_{name}")
        r = subprocess.run([runner, "--frames", os.path.join(d, "*"), "--out", out], capture_output=True, text=True)
        if r.returncode or "runtime error" in r.stderr:
            probs.append(f"rdae8 {name}: exit {r.returncode}: {r.stderr.strip()[-800:]}")
    probs += edge_run(4e4, "edge_ubsan", UBSAN_ENV)
    report(probs)


@test
def tiny_requantization_multiplier_compiles():
    """The same Conv with a bias of 1e9 on channel 3: the output range is
    then so wide that M = s_in * s_w / s_out < 2^-32, which lower_s8 stores
    with n capped at 62 and m < 2^30 (docs/numerics.md, commit df3665c).  The
    integer reference runs it; the optimized kernels' fv_conv2d_s8_check
    (runtime/kernels/conv2d_s8_pack.c) still demands m >= 2^30, packing fails,
    and codegen/emit.c emits no n1_packed array yet calls run_conv_s8 with it:
    the generated model.c does not compile ('n1_packed' undeclared)."""
    env()
    report(edge_run(1e9, "edge_tiny_multiplier"))


# --- valgrind -----------------------------------------------------------------------------

VG_ENV = {"BOARD_CFLAGS": "-march=x86-64-v3", "CFLAGS": "-O2 -g"}  # valgrind has no AVX-512


def valgrind(cmd, what, leaks="definite"):
    log = os.path.join(TMP, "valgrind_" + re.sub(r"\W+", "_", what) + ".log")
    r = subprocess.run(["valgrind", "--tool=memcheck", "--error-exitcode=99", "--leak-check=full",
                        f"--errors-for-leak-kinds={leaks}", "--track-origins=yes", f"--log-file={log}", *cmd],
                       capture_output=True, text=True, timeout=900)
    text = open(log).read()
    summary = re.findall(r"ERROR SUMMARY: (\d+) errors", text)
    if r.returncode or not summary or summary[-1] != "0":
        return [f"{what}: exit {r.returncode}, valgrind: {text[-2500:]}"]
    heap = re.findall(r"total heap usage: [^\n]*", text)
    print(f"  {what}: {summary[-1]} errors, {heap[-1] if heap else ''}")
    return []


@test
def valgrind_memcheck_generated_runner_and_fovea_run():
    """memcheck, no errors and no definite leaks: the generated rdae8 int8
    runner (built with -march=x86-64-v3: valgrind does not decode AVX-512) on
    two frames, and fovea run --precision fp32 and int8 from a build of the
    host tools with the same flags (build/host-vg, `make OUT=build/host-vg
    BOARD_CFLAGS=-march=x86-64-v3`)."""
    if not shutil.which("valgrind"):
        fvtest.skipped("valgrind is not installed (scripts/deps.sh core)")
        return
    e = env()
    probs = []
    frames = os.path.join(TMP, "vg_frames")
    c = e["src"][0][0]
    for i in range(2):
        npy_frame(os.path.join(frames, f"f{i}"), {n: np.stack([c[k] for k in ch])[None] * (1 + i) for n, ch in
                  [("color", ["color.R", "color.G", "color.B"]), ("albedo", ["albedo.R", "albedo.G", "albedo.B"]),
                   ("normal", ["normal.X", "normal.Y", "normal.Z"]), ("depth", ["depth.Z"]), ("roughness", ["roughness.Y"])]})
    runner = generated("valgrind", VG_ENV)
    probs += valgrind([runner, "--frames", os.path.join(frames, "*"), "--out", os.path.join(TMP, "vg_gen")],
                      "generated model_run", leaks="none")  # it frees nothing before exit: by design
    vg_out = os.path.join(ROOT, "build", "host-vg")
    # SANITIZE= : under make test SANITIZE=1 the variable reaches this make too, and an ASan build cannot run under valgrind
    r = subprocess.run(["make", "-s", "-j2", f"OUT={vg_out}", f"BOARD_CFLAGS={VG_ENV['BOARD_CFLAGS']}", "SANITIZE=",
                        os.path.join(vg_out, "fovea")], cwd=ROOT, capture_output=True, text=True,
                       env={k: v for k, v in os.environ.items() if k not in ("MAKEFLAGS", "MFLAGS", "SANITIZE")})
    if r.returncode:
        probs.append(f"cannot build build/host-vg/fovea: {r.stderr[-1500:]}")
    else:
        fv = os.path.join(vg_out, "fovea")
        one = os.path.join(frames, "f0")
        probs += valgrind([fv, "run", e["model"], "--precision", "fp32", "--frames", one, "--out",
                           os.path.join(TMP, "vg_fp32")], "fovea run fp32")
        probs += valgrind([fv, "run", e["model"], "--precision", "int8", "--qparams", e["q"], "--frames",
                           glob.glob(e["frames"])[0], "--out", os.path.join(TMP, "vg_int8")], "fovea run int8 (EXR)")
    report(probs)


# --- stack usage --------------------------------------------------------------------------

def stack_usage(cc, flags, sources, outdir, includes):
    """Compiles sources with -fstack-usage (two at a time); returns
    [(bytes, qualifier, file:function)]."""
    from concurrent.futures import ThreadPoolExecutor
    os.makedirs(outdir, exist_ok=True)

    def one(src):
        obj = os.path.join(outdir, re.sub(r"[/.]", "_", os.path.relpath(src, ROOT)) + ".o")
        sh([cc, "-std=c11", "-D_GNU_SOURCE", "-ffp-contract=off", "-O2", *flags, *[f"-I{i}" for i in includes],
            "-fstack-usage", "-c", src, "-o", obj])
        out = []
        for line in open(obj[:-2] + ".su"):
            loc, size, qual = line.rstrip("\n").split("\t")
            where = os.path.basename(src)
            if src.startswith(TMP):  # generated: name the model (TMP/stack_<model>/model.c)
                where = os.path.basename(os.path.dirname(src))[len("stack_"):] + "/" + where
            out.append((int(size), qual, f"{where}:{loc.split(':')[-1]}"))
        return out
    with ThreadPoolExecutor(2) as pool:
        return [row for rows in pool.map(one, sources) for row in rows]


def board_flags(board):
    """BOARD_CFLAGS and the -D flags the Makefile derives, from boards/<board>.mk."""
    mk = dict(re.findall(r"^(BOARD_\w+)\s*:=\s*(.*?)\s*$", open(os.path.join(ROOT, "boards", board + ".mk")).read(), re.M))
    flags = mk["BOARD_CFLAGS"].split()
    flags += ["-DFV_HAVE_DOTPROD=1"] if mk.get("BOARD_DOTPROD") == "1" else []
    flags += ["-DFV_HAVE_FP16=1"] if mk.get("BOARD_FP16") == "1" else []
    return flags


STACK_TARGETS = [("host", "gcc"), ("a76", "aarch64-linux-gnu-gcc"), ("a53", "aarch64-linux-gnu-gcc"),
                 ("armv7", "arm-linux-gnueabihf-gcc")]


@test
def stack_usage_of_target_code_is_bounded():
    """Every function of the generated rdae8 and deepfocus int8 models (model.c,
    weights.c) and of every runtime kernel and platform file, compiled with
    -fstack-usage for the host and (when the cross compilers are installed)
    cortex-a76 and armv7: none above 64 KiB, none dynamic (a VLA or alloca).
    Prints the table docs/robustness.md records."""
    e = env()
    runtime = sorted(glob.glob(os.path.join(ROOT, "runtime", "*.c")) + glob.glob(os.path.join(ROOT, "runtime", "kernels", "*.c")) +
                     [os.path.join(ROOT, "runtime", "platform", f)
                      for f in ["foveation.c", "frame_convert.c", "frame_window.c", "npy_frame.c", "plat_error.c"]])
    gens = []
    for name, model, q in [("rdae8", e["model"], e["q"]), ("deepfocus", e["deepfocus"], e["q_deepfocus"])]:
        d = os.path.join(TMP, "stack_" + name)
        sh([FOVEA, "compile", model, "--precision", "int8", "--qparams", q, "--board", "host", "--size", "128x128", "-o", d])
        gens.append(d)
    probs = []
    table = []
    for board, cc in STACK_TARGETS:
        flags = board_flags(board)
        if not shutil.which(cc):
            fvtest.skipped(f"{board} stack usage: cross compiler {cc} is not installed")
            continue
        rows = stack_usage(cc, flags, runtime, os.path.join(TMP, "su", board, "runtime"),
                           [os.path.join(ROOT, "include"), os.path.join(ROOT, "runtime", "kernels"), os.path.join(ROOT, "runtime", "platform")])
        for d in gens:
            rows += stack_usage(cc, flags, [os.path.join(d, "model.c"), os.path.join(d, "weights.c")],
                                os.path.join(TMP, "su", board, os.path.basename(d)),
                                [d, os.path.join(d, "fovea", "include"), os.path.join(d, "fovea", "kernels")])
        rows.sort(reverse=True)
        for size, qual, fn in rows:
            if size > STACK_CEILING:
                probs.append(f"{board}: {fn}: {size} bytes > {STACK_CEILING}")
            if qual.startswith("dynamic") and qual != "dynamic,bounded":
                probs.append(f"{board}: {fn}: {qual} stack ({size} bytes)")
        table.append((board, rows))
        print(f"  {board} ({cc} {' '.join(flags)}): {len(rows)} functions, largest:")
        for size, qual, fn in rows[:12]:
            print(f"    {size:8d}  {qual:16s} {fn}")
    dump = os.path.join(ROOT, "build", "robustness", "stack_usage.txt")
    os.makedirs(os.path.dirname(dump), exist_ok=True)
    with open(dump + ".tmp", "w") as f:
        for board, rows in table:
            for size, qual, fn in rows:
                f.write(f"{board}\t{size}\t{qual}\t{fn}\n")
    os.replace(dump + ".tmp", dump)
    print(f"  every function: {os.path.relpath(dump, ROOT)}")
    report(probs)


if __name__ == "__main__":
    try:
        fvtest.main()
    finally:
        shutil.rmtree(TMP, ignore_errors=True)
