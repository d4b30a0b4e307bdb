"""make report, the writing half: build/report/results.json -> report.csv and
report.md (docs/report.md describes every column)."""
import math
import os
import subprocess
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import cost_check  # noqa: E402
from common import FOVEA, OUT, ROOT, TASKS, load_results, model_path, pareto  # noqa: E402

CSV = os.path.join(OUT, "report.csv")
MD = os.path.join(OUT, "report.md")


def num(v, fmt="{:.3f}"):
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return ""
    if isinstance(v, float) and math.isinf(v):
        return "inf"
    return fmt.format(v)


def rows_of(res):
    """One row per model x precision, baseline and input, in report order."""
    rows = []
    for task in TASKS:
        for model in res["models"]:
            for prec in res["precisions"]:
                e = res["configs"].get(f"{model}_{prec}")
                if not e or e["task"] != task:
                    continue
                s = e.get("score", {})
                t128, t720 = e.get("time_128", {}), e.get("time_720p", {})
                cal = res["calibration"].get(model, {})
                r = {"kind": "model", "task": task, "method": model, "precision": prec, "threads": 1,
                     "eval_set": res["tasks"][task]["eval"],
                     "calib_set": res["tasks"][task]["calib"] if prec in ("int8", "mixed") else "",
                     "rmse": s.get("rmse"), "psnr_db": s.get("psnr_db"), "ssim": s.get("ssim"), "temporal": s.get("temporal"),
                     "host_ms_128": t128.get("median_ms"), "host_layer_medians_ms_128": t128.get("layer_medians_sum_ms"),
                     "host_ms_720p_scaled": t128["median_ms"] * res["scale_720p"] if t128 else None,
                     "host_ms_720p_measured": t720.get("median_ms"),
                     "host_ms_720p": t720.get("median_ms") or (t128["median_ms"] * res["scale_720p"] if t128 else None),
                     "host_ms_720p_source": "measured" if t720 else "scaled" if t128 else "",
                     "host_ms_720p_2t": (e.get("time_720p_2t") or {}).get("median_ms")
                                        or ((e["time_128_2t"]["median_ms"] * res["scale_720p"]) if "time_128_2t" in e else None),
                     "gmac_720p": e.get("cost", {}).get("xr2", {}).get("gmac"),
                     "mixed_fp16_layers": cal.get("mixed_fp16_layers") if prec == "mixed" else None,
                     "error": "; ".join(str(e[k]) for k in sorted(e) if k.endswith("error"))
                              + ("; " + s["error"] if "error" in s else "")}
                # 2 threads against 1 at the same size (the 720p runs, else 128x128)
                one = t720.get("median_ms") if "time_720p_2t" in e else t128.get("median_ms")
                two = (e.get("time_720p_2t") or e.get("time_128_2t") or {}).get("median_ms")
                r["speedup_2t"] = one / two if one and two else None
                r["threads"] = "1,2" if two else 1
                for b in res["boards"]:
                    cb = e.get("cost", {}).get(b, {})
                    r["cost_ms_" + b] = cb.get("ms")
                    r["budget_ms_" + b] = cb.get("budget_ms")
                    r["budget_" + b] = cb.get("verdict") or ""
                rows.append(r)
        for b, e in res["baselines"].items():
            if e["task"] != task:
                continue
            s = e.get("score", {})
            r = {"kind": "baseline", "task": task, "method": b, "precision": "fp32 (C)", "threads": 1,
                 "eval_set": res["tasks"][task]["eval"], "calib_set": "", "rmse": s.get("rmse"), "psnr_db": s.get("psnr_db"),
                 "ssim": s.get("ssim"), "temporal": s.get("temporal"), "host_ms_128": e.get("ms_per_frame_128"),
                 "host_ms_720p_scaled": e["ms_per_frame_128"] * res["scale_720p"] if "ms_per_frame_128" in e else None,
                 "host_ms_720p": e["ms_per_frame_128"] * res["scale_720p"] if "ms_per_frame_128" in e else None,
                 "host_ms_720p_source": "scaled" if "ms_per_frame_128" in e else "",
                 "error": e.get("error", "")}
            rows.append(r)
        s = res.get("inputs_score", {}).get(task)
        if s:
            rows.append({"kind": "input", "task": task, "method": TASKS[task]["input_label"].replace(" ", "_"), "precision": "",
                         "threads": "", "eval_set": res["tasks"][task]["eval"], "rmse": s.get("rmse"),
                         "psnr_db": s.get("psnr_db"), "ssim": s.get("ssim"), "temporal": s.get("temporal")})
    return rows


def columns(res):
    return (["kind", "task", "method", "precision", "threads", "eval_set", "calib_set", "rmse", "psnr_db", "ssim", "temporal",
             "host_ms_128", "host_layer_medians_ms_128", "host_ms_720p_scaled", "host_ms_720p_measured", "host_ms_720p",
             "host_ms_720p_source", "host_ms_720p_2t", "speedup_2t", "gmac_720p"]
            + ["cost_ms_" + b for b in res["boards"]] + [c + b for b in res["boards"] for c in ("budget_ms_", "budget_")]
            + ["mixed_fp16_layers", "error"])


def write_csv(res, rows):
    cols = columns(res)
    with open(CSV + ".tmp", "w") as f:
        f.write(",".join(cols) + "\n")
        for r in rows:
            out = []
            for c in cols:
                v = r.get(c)
                v = num(v, "{:.6g}") if isinstance(v, float) else ("" if v is None else str(v))
                out.append('"' + v.replace('"', '""') + '"' if ("," in v or '"' in v) else v)
            f.write(",".join(out) + "\n")
    os.replace(CSV + ".tmp", CSV)


def md_table(header, rows):
    s = "| " + " | ".join(header) + " |\n|" + "|".join("---" for _ in header) + "|\n"
    for r in rows:
        s += "| " + " | ".join(r) + " |\n"
    return s


def cost_classes(res):
    """The host cost model per layer class, pooled over every config's per-layer table
    (host_tools/report/cost_check.py; 1280x720 where it ran, else 128x128)."""
    L = []
    for tag, size in (("720p", "1280x720"), ("128", "128x128")):
        specs = [os.path.join(ROOT, e["calibrate_csv_" + tag]) + ":" + model_path(e["model"])
                 for e in res["configs"].values() if e.get("calibrate_csv_" + tag)
                 and os.path.exists(os.path.join(ROOT, e["calibrate_csv_" + tag]))]
        if not specs:
            continue
        runs = cost_check.read(specs)
        L.append(f"## Cost model checked by layer class (board host, 1 core, {size})\n")
        L.append("\n".join(cost_check.fmt_table(
            "Measured / predicted per layer, pooled over every model and precision timed at this size "
            f"({len(runs)} runs); the median of each class, and its range. The host profile's constants are "
            "checked against 1.5x: `bench/cost_check.sh` (docs/profiling.md) refits them when a class is off.",
            cost_check.class_table(runs))) + "\n")
        L.append("\n".join(cost_check.fmt_table("3x3 convolutions by width:", cost_check.conv_width_table(runs))) + "\n")
    return L


SECTION = {"denoise": "Denoising", "focus": "Defocus",
           "display": "Multifocal display (smoke model; retinal-image PSNR on its own training stack)"}


def main():
    res = load_results()
    rows = rows_of(res)
    write_csv(res, rows)
    L = []
    L.append(f"# Fovea report\n\n{res['started']}, commit {res['git']}, {res['cpu']} ({res['nproc']} cores); "
             f"measured in {res['total_s']:.0f} s (stages: A {res['stage_a_s']:.0f} s, B {res['stage_b_s']:.0f} s, "
             f"C {res['stage_c_s']:.0f} s), {res.get('cpu_s', 0):.0f} s of CPU in the commands. Produced by `make report` (`scripts/report.sh`); docs/report.md explains "
             f"every number.\n")
    la = res["load"]
    L.append("- **Error** against the converged (1024 spp) reference, `fovea compare`, mean over the evaluation frames: "
             "denoisers on `seq_09003` (8 frames, 128x128), DeepFocus on `view_09103` (2 focus distances; temporal "
             "error not meaningful there, left empty), the multifocal smoke model on `stack_09201` (64x64, 5 accommodations; "
             "its 4 planes scored through the eye: `fovea retinal` on each plane file at the frame's accommodation, "
             "pupil and focal length, against the thin-lens reference; `multifocal-linear` the same way). Outputs of `fovea run --precision P` (the host reference the "
             "generated code matches: int8 bit for bit, fp32/fp16 per tests/py/test_codegen.py).")
    L.append("- **Calibration** (int8, mixed): `fovea calibrate --budget-psnr` on `seq_09001`+`seq_09002` "
             "(DeepFocus: `view_09101`+`view_09102`), never on the evaluation set, except for the multifocal **smoke "
             "model**: there is one fixture stack, so it is calibrated on `stack_09201`, the stack it was trained and "
             "is scored on (docs/zoo.md): its PSNR says nothing of quality on unseen views.")
    L.append(f"- **Time on this machine**: the generated code (`fovea compile --board host`, `model_run_profile`), "
             f"1 thread, median frame "
             f"at {res['time_size']} over the evaluation inputs (first frame skipped; the 64x64 display stack enlarged to it by nearest neighbour); `x{res['scale_720p']:.2f}` scales "
             f"it to 1280x720 by pixel count. {', '.join(res.get('precisions_720p', ['int8']))} also ran at 1280x720 "
             f"itself (3 frames or more, first skipped): the **host ms 720p** column is that run where it exists, "
             f"else the scaled time (marked ~). **2 threads**: the generated Makefile's `model_run_mt` (THREADS=2: "
             f"convolution rows split over a pool), the runner's median over all frames, at the same size; speed-up "
             f"against 1 thread at that size. "
             f"Load average {' '.join(la['timing_start'])} at the start of the timing and "
             f"{' '.join(la['timing_end'])} at its end: a shared machine, see \"Timing quality\".")
    L.append("- **Cost model** (`fovea budget`, docs/profiling.md): each board profile at 1280x720, all its cores, "
             "per layer max(MACs / compute rate, bytes / DRAM bandwidth): a floor for tuned kernels.")
    L.append("- **Baselines**: `fovea baseline --time`, the filter's own wall time per frame at 128x128 (EXR "
             "reading and writing excluded; median over the frames, median of 3 runs), one thread, scaled the same way. "
             "bench/baselines/run.sh times them at 1280x720 directly (docs/baselines.md).\n")
    bcols = [b for b in res["boards"]]
    for task in TASKS:
        tr = [r for r in rows if r["task"] == task]
        if not tr:
            continue
        L.append(f"## {SECTION.get(task, task)}: {res['tasks'][task]['eval']}\n")
        header = ["method", "precision", "PSNR dB", "SSIM", "RMSE", "temporal", "host ms 128²", "host ms 128² (layer medians)",
                  "host ms 720p", "2 threads", "speed-up"] + [f"{b} ms" for b in bcols] + ["xr2 budget"]
        body = []
        for r in tr:
            body.append([r["method"], r.get("precision") or "", num(r.get("psnr_db"), "{:.2f}"), num(r.get("ssim"), "{:.4f}"),
                         num(r.get("rmse"), "{:.4f}"), num(r.get("temporal"), "{:.4f}"), num(r.get("host_ms_128"), "{:.2f}"),
                         num(r.get("host_layer_medians_ms_128"), "{:.2f}"),
                         ("~" if r.get("host_ms_720p_source") == "scaled" else "") + num(r.get("host_ms_720p"), "{:.0f}"),
                         ("~" if r.get("host_ms_720p_source") == "scaled" and r.get("host_ms_720p_2t") else "")
                         + num(r.get("host_ms_720p_2t"), "{:.0f}"), num(r.get("speedup_2t"), "{:.2f}x")]
                        + [num(r.get("cost_ms_" + b), "{:.1f}") for b in bcols]
                        + [(f"{r['budget_xr2']} {num(r.get('budget_ms_xr2'), '{:.1f}')}" if r.get("budget_xr2") else "")])
        L.append(md_table(header, body))
        errs = [f"{r['method']} {r['precision']}: {r['error']}" for r in tr if r.get("error")]
        if errs:
            L.append("Failures: " + "; ".join(errs) + "\n")
        # the Pareto front on this machine
        pts = [(r["host_ms_720p"], r["psnr_db"], f"{r['method']} {r.get('precision') or ''}".strip()) for r in tr
               if r["kind"] != "input" and r.get("host_ms_720p") and r.get("psnr_db") is not None]
        front = pareto([(p[0], p[1]) for p in pts])
        L.append("Pareto front (host ms 720p; PSNR): "
                 + ", ".join(f"{pts[i][2]} ({pts[i][0]:.0f} ms, {pts[i][1]:.2f} dB)" for i in front) + ".")
        cpts = [(r["cost_ms_xr2"], r["psnr_db"], f"{r['method']} {r['precision']}") for r in tr
                if r["kind"] == "model" and r.get("cost_ms_xr2") and r.get("psnr_db") is not None]
        cf = pareto([(p[0], p[1]) for p in cpts])
        L.append("On xr2 by the cost model: " + ", ".join(f"{cpts[i][2]} ({cpts[i][0]:.1f} ms, {cpts[i][1]:.2f} dB)"
                                                        for i in cf) + ".\n")
    # calibration
    L.append("## Calibration (int8 and mixed)\n")
    body = []
    for m, c in res["calibration"].items():
        tries = ", ".join(f"{t['budget_psnr']:.2f} dB: {'met' if t['rc'] == 0 else 'not met'}" for t in c["tries"])
        body.append([m, c["calib_set"], num(c.get("int8_psnr_vs_fp32"), "{:.2f}"), num(c.get("budget_psnr"), "{:.2f}"),
                     num(c.get("mixed_psnr_vs_fp32"), "{:.2f}"), str(c.get("mixed_fp16_layers", "")),
                     num(c.get("mixed_cost_vs_int8"), "{:.3f}"), tries, f"{c['seconds']:.0f}"])
    L.append(md_table(["model", "calibration set", "int8 PSNR vs fp32", "mixed budget", "mixed PSNR vs fp32",
                       "fp16 layers", "mixed cost / int8", "searches", "s"], body))
    L.append("PSNRs here are against the fp32 model on the calibration frames (what `--budget-psnr` controls). The "
             "mixed budget is MIXED_PSNR in host_tools/report/run_report.py (about 0.7 dB above all-int8 on the "
             "committed models) or REPORT_MIXED_PSNR; when even all-fp16 misses it, the search is rerun halfway "
             "between all-int8 and its best round.\n")
    # cost model against this machine
    L.append("## Cost model against this machine (`fovea budget --calibrate-host`, 1 core, 128x128)\n")
    body = []
    for key, e in res["configs"].items():
        c = e.get("calibrate_host")
        if not c:
            continue
        meas = c["measured_layers_ms"] or (c["conv_measured_ms"] + c["other_measured_ms"])
        body.append([e["model"], e["precision"], f"{meas:.2f}", f"{c['predicted_ms_1core']:.3f}",
                     f"{meas / c['predicted_ms_1core']:.1f}" if c["predicted_ms_1core"] else "",
                     f"{c['conv_measured_ms']:.2f}", f"{c['conv_predicted_ms']:.3f}",
                     f"{c['conv_measured_ms'] / c['conv_predicted_ms']:.1f}" if c["conv_predicted_ms"] else "",
                     num(c.get("conv_gmacs"), "{:.1f}"), f"{c['other_measured_ms']:.2f}", f"{c['other_predicted_ms']:.3f}",
                     f"{c['other_measured_ms'] / c['other_predicted_ms']:.1f}" if c["other_predicted_ms"] else ""])
    L.append(md_table(["model", "precision", "measured ms (layer medians)", "predicted ms", "ratio", "Conv measured",
                       "Conv predicted", "Conv ratio", "Conv GMAC/s", "other measured", "other predicted", "other ratio"],
                      body))
    L.append("Predicted: board host's constants on 1 core (model_run_profile is built with one thread): the host "
             "row of codegen/board_cost.c (2500 MHz x 128 int8 / 32 fp32 MACs per cycle, the Conv efficiencies "
             "and DRAM bandwidth fitted by bench/cost_check.sh). Ratio = measured / predicted. "
             "Per-layer tables: `build/report/work/trace/*.calibrate.csv`.\n")
    L += cost_classes(res)
    # timing quality
    L.append("## Timing quality\n")
    body = []
    for key, e in res["configs"].items():
        for tag in ("128", "720p"):
            t = e.get("time_" + tag)
            if not t:
                continue
            gap = 100 * (t["median_ms"] - t["in_frame_sum_ms"]) / t["median_ms"]
            mgap = 100 * (t["median_ms"] - t["layer_medians_sum_ms"]) / t["median_ms"]
            body.append([e["model"], e["precision"], t["size"], str(t["frames"]), f"{t['median_ms']:.2f}", f"{t['min_ms']:.2f}",
                         f"{t['p99_ms']:.2f}", f"{gap:.1f}%", f"{mgap:.1f}%", f"{t['interrupted_frames']}"])
    L.append(md_table(["model", "precision", "size", "frames", "median ms", "min ms", "p99 ms", "gap: in-frame layers",
                       "gap: layer medians", "interrupted frames"], body))
    L.append("Gaps are (median frame - sum) / median frame, as `fovea profile` prints them; interrupted frames have a "
             "layer slice over 3x its median (docs/profiling.md).\n")
    # scaling check
    body = []
    for key, e in res["configs"].items():
        a, b = e.get("time_128"), e.get("time_720p")
        if a and b:
            body.append([e["model"], e["precision"], f"{a['median_ms']:.2f}", f"{a['median_ms'] * res['scale_720p']:.0f}",
                         f"{b['median_ms']:.0f}", f"{b['median_ms'] / (a['median_ms'] * res['scale_720p']):.2f}"])
    if body:
        L.append("## Scaling check: 128x128 x 56.25 against a real 1280x720 run\n")
        L.append("Small frames stay in the caches and, on this busy machine, are interrupted about once each; "
                 "1280x720 frames stream from DRAM and average the interruptions out. Where the ratio is far from 1, "
                 "the scaled fp16 and baseline times are correspondingly rough.\n")
        L.append(md_table(["model", "precision", "128² ms", "x56.25", "720p ms", "720p / scaled"], body))
    # selection examples
    L.append("## `fovea select` on this report\n")
    for budget in (30, 35, 37, 39):
        r = subprocess.run([FOVEA, "select", "--budget-psnr", str(budget), "--board", "xr2", "--report", CSV],
                           capture_output=True, text=True)
        L.append(f"```\n$ fovea select --budget-psnr {budget} --board xr2\n{(r.stdout + r.stderr).rstrip()}\n```\n")
    L.append("## Files\n\n- `report.csv`: this table, one row per model x precision, baseline and input\n"
             "- `pareto.png`: error against time with the Pareto front; `crops_denoise.png`, `crops_focus.png`, "
             "`crops_display.png` (retinal images)\n"
             "- `results.json`: everything measured; `log.txt`: every command with its time\n"
             "- `work/`: qparams, outputs, generated code, traces, per-layer profiles and cost tables\n")
    with open(MD + ".tmp", "w") as f:
        f.write("\n".join(L))
    os.replace(MD + ".tmp", MD)
    print(open(MD).read())


if __name__ == "__main__":
    main()
