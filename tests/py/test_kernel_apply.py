"""KernelApply (ai.fovea.KernelApply, issue 14's kernel-predicting output),
added through docs/adding-an-operator.md: the fp32 reference against an
independent numpy sum, fp16 and int8 within their error; the export of
host_tools/zoo/kernel_apply.py against torch and onnx_ref.py; generated code
(Softmax -> KernelApply; int8 bit for bit with `fovea run --precision int8`,
fp16 bit for bit,
untiled and in bands of 1 and 3 rows, on the host and host-avx2 boards and
on a53 under qemu);
one-line refusals.  Small frames; the 5 builds of generated code take about a
minute of CPU."""
import glob
import os
import shutil
import subprocess
import sys
import tempfile

import numpy as np
import onnx
import torch
from onnx import TensorProto, helper, numpy_helper

import fvtest
from fvtest import FOVEA, ROOT, test

sys.path.insert(0, os.path.join(ROOT, "host_tools", "zoo"))
import kernel_apply as KA  # noqa: E402
import onnx_ref  # noqa: E402

torch.set_num_threads(1)
TMP = tempfile.mkdtemp(prefix="fv_kapply_")


def fovea(*args):
    return subprocess.run([FOVEA] + [str(a) for a in args], capture_output=True, text=True, errors="replace")


def ok(r):
    assert r.returncode == 0, f"exit {r.returncode}: {r.stderr.strip()[-2000:]}"
    return r


def sh(cmd):
    r = subprocess.run(cmd, capture_output=True, text=True, errors="replace")
    assert r.returncode == 0, f"{' '.join(cmd)}: {r.stderr.strip()[-2000:]}"
    return r


def one_line_failure(r, must_name):
    assert r.returncode > 0, f"exit {r.returncode}\n{r.stderr}"
    lines = [l for l in r.stderr.splitlines() if l.strip()]
    assert len(lines) == 1 and must_name in lines[0], (must_name, r.stderr)


def independent_kernel_apply(x, w, k):
    """The definition (kernel_apply.h), pixel by pixel in float64: clamped taps."""
    n, c, h, wd = x.shape
    r = (k - 1) // 2
    y = np.zeros(x.shape, np.float64)
    for i in range(h):
        for j in range(wd):
            for t in range(k * k):
                si = min(max(i + t // k - r, 0), h - 1)
                sj = min(max(j + t % k - r, 0), wd - 1)
                y[:, :, i, j] += w[:, t, i, j].astype(np.float64)[:, None] * x[:, :, si, sj]
    return y


def softmax_apply_model(path, k, h, w):
    """x [1,3,h,w] filtered by Softmax(logits [1,k*k,h,w]) over the channels."""
    g = helper.make_graph(
        [helper.make_node("Softmax", ["logits"], ["weights"], axis=1, name="softmax"),
         helper.make_node("KernelApply", ["x", "weights"], ["y"], domain="ai.fovea", kernel_size=k, name="apply")],
        "kapply",
        [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, 3, h, w]),
         helper.make_tensor_value_info("logits", TensorProto.FLOAT, [1, k * k, h, w])],
        [helper.make_tensor_value_info("y", TensorProto.FLOAT, [1, 3, h, w])])
    m = helper.make_model(g, opset_imports=[helper.make_opsetid("", 13), helper.make_opsetid("ai.fovea", 1)])
    onnx.checker.check_model(m)
    onnx.save(m, path)
    return m


def write_frames(d, frames):
    for i, fr in enumerate(frames):
        fd = os.path.join(d, f"frame_{i:05d}")
        os.makedirs(fd, exist_ok=True)
        for name, v in fr.items():
            np.save(os.path.join(fd, name + ".npy"), v.astype(np.float32))
    return os.path.join(d, "frame_*")


def run_one(model, inputs, precision, qparams=None):
    d = tempfile.mkdtemp(dir=TMP, prefix="run")
    args = ["run", model, "--precision", precision, "--out", os.path.join(d, "out")]
    if qparams:
        args += ["--qparams", qparams]
    for name, v in inputs.items():
        np.save(os.path.join(d, name + ".npy"), v.astype(np.float32))
        args += ["--input", f"{name}={d}/{name}.npy"]
    ok(fovea(*args))
    return np.load(os.path.join(d, "out", "y.npy"))


@test
def reference_equals_an_independent_sum_in_every_precision():
    """fp32 within float rounding of the float64 definition (windows 5 and 7,
    the 7 wider than the 5-row frame, so most taps clamp); edge padding keeps a
    flat frame flat to its borders; fp16 within binary16 rounding; int8 within
    a few quantization steps of the output range."""
    rng = np.random.default_rng(14)
    for k, h, w in [(5, 9, 13), (7, 5, 11)]:
        path = os.path.join(TMP, f"kapply{k}.onnx")
        softmax_apply_model(path, k, h, w)
        x = (rng.random((1, 3, h, w)) * 4).astype(np.float32)
        logits = (rng.standard_normal((1, k * k, h, w)) * 2).astype(np.float32)
        e = np.exp(np.float64(logits) - logits.max(axis=1, keepdims=True))
        weights = e / e.sum(axis=1, keepdims=True)
        want = independent_kernel_apply(np.float64(x), weights, k)
        got = run_one(path, {"x": x, "logits": logits}, "fp32")
        assert got.shape == want.shape
        err = float(np.abs(got - want).max())
        assert err <= 4e-6 * float(np.abs(x).max()), (k, "fp32", err)
        flat = run_one(path, {"x": np.full_like(x, 1.5), "logits": logits}, "fp32")
        assert float(np.abs(flat - 1.5).max()) <= 2e-6, (k, "flat", float(np.abs(flat - 1.5).max()))
        got16 = run_one(path, {"x": x, "logits": logits}, "fp16")
        err16 = float(np.abs(got16 - want).max())
        assert err16 <= 4e-3 * float(np.abs(x).max()), (k, "fp16", err16)
        frames = [{"x": (rng.random((1, 3, h, w)) * 4).astype(np.float32),
                   "logits": (rng.standard_normal((1, k * k, h, w)) * 2).astype(np.float32)} for _ in range(3)]
        frames.append({"x": x, "logits": logits})
        q = os.path.join(TMP, f"kapply{k}.fvq")
        # minmax: the percentile method clips the rare large weights (measured here: 0.12 against 0.05)
        ok(fovea("calibrate", path, "--frames", write_frames(os.path.join(TMP, f"calib{k}"), frames), "--method", "minmax",
                 "-o", q))
        got8 = run_one(path, {"x": x, "logits": logits}, "int8", q)
        err8, mean8 = float(np.abs(got8 - want).max()), float(np.abs(got8 - want).mean())
        # x and y in steps of about 4/255, each weight within half a step of its range: measured
        # 0.049 / 0.012 (k 5) and 0.054 / 0.016 (k 7), max / mean
        assert err8 <= 0.08 and mean8 <= 0.025, (k, "int8", err8, mean8)


@test
def torch_export_is_one_node_that_fovea_and_onnx_ref_run():
    """kernel_apply.py: differentiable torch in training, one ai.fovea node in
    the export; fovea's fp32 and onnx_ref.py agree with torch."""
    torch.manual_seed(3)

    class Net(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.conv = torch.nn.Conv2d(3, 9, 3, padding=1)
            self.apply_filter = KA.KernelApply(3)

        def forward(self, x):
            return self.apply_filter(x, torch.softmax(self.conv(x), dim=1))

    net = Net().eval()
    x = torch.rand(1, 3, 7, 10) * 3
    x.requires_grad_(True)
    net(x).sum().backward()  # trains: gradients reach the input and the conv
    assert x.grad is not None and net.conv.weight.grad is not None
    with torch.no_grad():
        want = net(x).numpy()
    path = os.path.join(TMP, "torch_kapply.onnx")
    torch.onnx.export(net, (x.detach(),), path, input_names=["x"], output_names=["y"], opset_version=13,
                      custom_opsets=KA.CUSTOM_OPSETS)
    m = onnx.load(path)
    ka = [n for n in m.graph.node if n.op_type == "KernelApply"]
    assert len(ka) == 1 and ka[0].domain == "ai.fovea", [(n.domain, n.op_type) for n in m.graph.node]
    assert helper.get_attribute_value(ka[0].attribute[0]) == 3
    ref = onnx_ref.run(m, {"x": x.detach().numpy()})["y"]
    assert float(np.abs(ref - want).max()) <= 1e-5, float(np.abs(ref - want).max())
    got = run_one(path, {"x": x.detach().numpy()}, "fp32")
    assert float(np.abs(got - want).max()) <= 1e-5, float(np.abs(got - want).max())


def codegen_model(path, k, h, w):
    """Conv -> Softmax over the channels (the weights) -> KernelApply -> Conv:
    the kernel-predicting output, in a chain whose bands need KernelApply's
    halo (Softmax runs in float in an int8 model, outside bands)."""
    rng = np.random.default_rng(k)
    init = [numpy_helper.from_array((rng.standard_normal((k * k, 4, 3, 3)) * 0.3).astype(np.float32), "wc"),
            numpy_helper.from_array((rng.standard_normal(k * k) * 0.1).astype(np.float32), "bc"),
            numpy_helper.from_array((rng.standard_normal((3, 3, 3, 3)) * 0.3).astype(np.float32), "wo")]
    g = helper.make_graph(
        [helper.make_node("Conv", ["feat", "wc", "bc"], ["logits"], pads=[1, 1, 1, 1], name="conv_weights"),
         helper.make_node("Softmax", ["logits"], ["weights"], axis=1, name="softmax"),
         helper.make_node("KernelApply", ["x", "weights"], ["filtered"], domain="ai.fovea", kernel_size=k, name="apply"),
         helper.make_node("Conv", ["filtered", "wo"], ["y"], pads=[1, 1, 1, 1], name="conv_out")],
        "kapply_codegen",
        [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, 3, h, w]),
         helper.make_tensor_value_info("feat", TensorProto.FLOAT, [1, 4, h, w])],
        [helper.make_tensor_value_info("y", TensorProto.FLOAT, [1, 3, h, w])], init)
    m = helper.make_model(g, opset_imports=[helper.make_opsetid("", 13), helper.make_opsetid("ai.fovea", 1)])
    onnx.checker.check_model(m)
    onnx.save(m, path)


def assert_bit_equal(out, ref, what):
    files = sorted(os.path.relpath(f, ref) for f in glob.glob(os.path.join(ref, "*", "y.npy")))
    assert files, ref
    for rel in files:
        a, b = np.load(os.path.join(out, rel)), np.load(os.path.join(ref, rel))
        bad = int((a.view(np.uint32) != b.view(np.uint32)).sum())
        assert a.shape == b.shape and bad == 0, f"{what} {rel}: {bad} of {a.size} values differ"


@test
def generated_code_equals_the_interpreter_bit_for_bit():
    """int8 (the AVX2 twin in generated code and in the interpreter) untiled and
    in bands of 1 and 3 rows (KernelApply inside a fused chain, its halo
    (k - 1) / 2 recomputed), on the host and host-avx2 boards, and the NEON twin
    on a53 under qemu; fp16 in bands of 2 rows.  Other windows and widths: test_ukernels (twin against reference)."""
    h, w = 11, 21  # 21: one vector of 8 plus edge pixels for k = 5
    frames = os.path.join(TMP, "cg_frames")
    rng = np.random.default_rng(18)
    glob_ = write_frames(frames, [{"x": (rng.random((1, 3, h, w)) * 3).astype(np.float32),
                                   "feat": rng.standard_normal((1, 4, h, w)).astype(np.float32)} for _ in range(2)])
    k = 5
    model = os.path.join(TMP, f"cg{k}.onnx")
    codegen_model(model, k, h, w)
    q = os.path.join(TMP, f"cg{k}.fvq")
    ok(fovea("calibrate", model, "--frames", glob_, "--method", "minmax", "-o", q))
    # each build compiles the kernels: 5 builds keep the test near a minute on a loaded 2-core machine
    cases = {"int8": [("host", ["--untiled"]), ("host", ["--band-rows", "1"]), ("host-avx2", ["--band-rows", "3"])],
             "fp16": [("host", ["--band-rows", "2"])]}
    if shutil.which("aarch64-linux-gnu-gcc") and shutil.which("qemu-aarch64"):  # the NEON twin
        cases["int8"].append(("a53", ["--band-rows", "3"]))
    else:
        fvtest.skipped("aarch64-linux-gnu-gcc or qemu-aarch64 missing: the NEON twin in generated code")
    for precision, configs in cases.items():
        ref = os.path.join(TMP, f"ref_{k}_{precision}")
        qp = ["--qparams", q] if precision == "int8" else []
        ok(fovea("run", model, "--precision", precision, *qp, "--frames", glob_, "--out", ref))
        for board, extra in configs:
            d = os.path.join(TMP, f"gen_{k}_{precision}_{board}_{extra[-1]}")
            r = ok(fovea("compile", model, "--precision", precision, *qp, "--board", board, "-o", d, *extra))
            chains = int(r.stdout.split(" fused chain")[0].rsplit(" ", 1)[1])
            assert (chains == 0) == (extra == ["--untiled"]), (board, extra, r.stdout)
            src = open(os.path.join(d, "model.c")).read()
            twin = "neon" if board == "a53" else "avx2"
            want_call = f"fv_kernel_apply_s8_rows_{twin}" if precision == "int8" else "fv_kernel_apply_f16_rows_ref"
            softmax_call = "fv_softmax_f16_ref" if precision == "fp16" else "fv_softmax_f32_ref"
            assert want_call in src and softmax_call in src, (board, precision)
            binary = "model_run_poison" if extra == ["--band-rows", "1"] else "model_run"
            cross = ["CROSS_COMPILE=aarch64-linux-gnu-"] if board == "a53" else []
            sh(["make", "-s", "-j2", "-C", d, *cross, binary])
            out = os.path.join(d, "out")
            qemu = ["qemu-aarch64", "-cpu", "cortex-a53", "-L", "/usr/aarch64-linux-gnu"] if board == "a53" else []
            sh(qemu + [os.path.join(d, binary), "--frames", glob_, "--out", out])
            assert_bit_equal(out, ref, f"k {k} {precision} {board} {' '.join(extra)} ({chains} chains)")
            shutil.rmtree(d)


@test
def bad_kernel_apply_nodes_are_refused_in_one_line():
    def model(path, k, wch, domain="ai.fovea"):
        g = helper.make_graph(
            [helper.make_node("KernelApply", ["x", "w"], ["y"], domain=domain, kernel_size=k, name="the_apply")], "bad",
            [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, 3, 6, 6]),
             helper.make_tensor_value_info("w", TensorProto.FLOAT, [1, wch, 6, 6])],
            [helper.make_tensor_value_info("y", TensorProto.FLOAT, [1, 3, 6, 6])])
        onnx.save(helper.make_model(g, opset_imports=[helper.make_opsetid("", 13), helper.make_opsetid(domain or "x", 1)]), path)
        return path
    p = os.path.join(TMP, "bad.onnx")
    one_line_failure(fovea("info", model(p, 4, 16)), "kernel_size 4 (supported: odd, 1 to 21)")
    one_line_failure(fovea("info", model(p, 23, 529)), "kernel_size 23")
    one_line_failure(fovea("info", model(p, 3, 8)), "weights must be [1, 9, 6, 6] for kernel_size 3")
    one_line_failure(fovea("info", model(p, 3, 9, domain="")), "operator KernelApply is not supported")
    one_line_failure(fovea("info", model(p, 3, 9, domain="com.other")), "operator com.other.KernelApply is not supported")
    ok(fovea("info", model(p, 3, 9)))


if __name__ == "__main__":
    try:
        fvtest.main()
    finally:
        shutil.rmtree(TMP, ignore_errors=True)
