"""Shared pieces of make report (docs/report.md): paths, the evaluation setup,
EXR reading and the tone map of docs/baselines.md."""
import glob
import json
import os

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
OUT = os.environ.get("REPORT_OUT", os.path.join(ROOT, "build", "report"))
FOVEA = os.environ.get("FOVEA_BIN", os.path.join(ROOT, "build", "host", "fovea"))
RESULTS = os.path.join(OUT, "results.json")

# Which task each model family serves (the name before its width/variant); a family
# not listed here is left out of the report rather than scored on the wrong data.
FAMILY_TASK = {"rdae": "denoise", "unet": "denoise", "deepfocus": "focus", "multifocal": "display"}
ZOO_ORDER = ["rdae8", "rdae16", "rdae32", "unet16", "deepfocus", "multifocal"]


def family_task(model):
    for fam, task in FAMILY_TASK.items():
        if model.startswith(fam):
            return task
    return None


def zoo_models():
    """Every models/*.onnx whose family has a task: ZOO_ORDER first, others by name."""
    names = {os.path.basename(p)[:-len(".onnx")] for p in glob.glob(os.path.join(ROOT, "models", "*.onnx"))}
    names = {m for m in names if family_task(m)}
    return [m for m in ZOO_ORDER if m in names] + sorted(names - set(ZOO_ORDER))


ZOO = zoo_models()
PRECISIONS = ["fp32", "fp16", "int8", "mixed"]
BOARDS = sorted(os.path.basename(p)[:-3] for p in glob.glob(os.path.join(ROOT, "boards", "*.mk")))
BOARD_SIZE = (1280, 720)          # the cost model's frame
TIME_SIZE = (128, 128)            # the fixtures' frame: every model x precision is timed here
SCALE_720P = BOARD_SIZE[0] * BOARD_SIZE[1] / (TIME_SIZE[0] * TIME_SIZE[1])   # 56.25

DENOISE = os.path.join(ROOT, "tests", "data", "denoise")
FOCUS = os.path.join(ROOT, "tests", "data", "focus")
DISPLAY = os.path.join(ROOT, "tests", "data", "display")
# Calibrate on two sequences (views), evaluate on the third: never on what was calibrated.
TASKS = {
    "denoise": {
        "calib": [os.path.join(DENOISE, "seq_09001", "*.exr"), os.path.join(DENOISE, "seq_09002", "*.exr")],
        "calib_glob": os.path.join(DENOISE, "seq_0900[12]", "*.exr"),
        "eval": os.path.join(DENOISE, "seq_09003", "*.exr"),
        "eval_name": "seq_09003",
        "calib_name": "seq_09001+seq_09002",
        "baselines": ["atrous", "svgf"],
        "input_label": "1 spp input",
    },
    "focus": {
        "calib_glob": os.path.join(FOCUS, "view_0910[12]_f*.exr"),
        "eval": os.path.join(FOCUS, "view_09103_f*.exr"),
        "eval_name": "view_09103",
        "calib_name": "view_09101+view_09102",
        "baselines": ["gather"],
        "input_label": "all-in-focus input",
    },
    # The multifocal model's planes are scored through the eye: `fovea retinal` on each
    # plane file (the frame's accommodation from its header), then `fovea compare`
    # against the thin-lens reference.  There is one fixture stack, so the smoke model
    # is calibrated and scored on the stack it was trained on.
    "display": {
        "calib_glob": os.path.join(DISPLAY, "stack_09201_f*.exr"),
        "eval": os.path.join(DISPLAY, "stack_09201_f*.exr"),
        "eval_name": "stack_09201",
        "calib_name": "stack_09201 (the evaluation stack: one fixture stack)",
        "baselines": ["multifocal-linear"],
        "input_label": "all-in-focus input",
        "retinal": True,
    },
}


def task_of(model):
    task = family_task(model)
    if task is None:
        raise SystemExit(f"report: {model}: no task for this model family (common.FAMILY_TASK)")
    return task


# make report copies the models here first: the zoo is retrained and re-exported while
# other work goes on, and one run must use one version of each file throughout
MODEL_DIR = os.path.join(OUT, "work", "models")


def model_path(model):
    return os.path.join(MODEL_DIR, model + ".onnx")


def load_results():
    if not os.path.exists(RESULTS):
        raise SystemExit(f"report: {RESULTS}: missing (run scripts/report.sh)")
    with open(RESULTS) as f:
        return json.load(f)


def save_json(path, obj):
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        json.dump(obj, f, indent=1, sort_keys=True)
    os.replace(tmp, path)


def read_exr(path, layer):
    """layer.R/G/B of an EXR as an HxWx3 float32 array ('' means R, G, B)."""
    import numpy as np
    import OpenImageIO as oiio
    inp = oiio.ImageInput.open(path)
    if inp is None:
        raise SystemExit(f"report: {path}: cannot open: {oiio.geterror()}")
    spec = inp.spec()
    data = inp.read_image(format="float")
    inp.close()
    names = list(spec.channelnames)
    pre = layer + "." if layer else ""
    try:
        idx = [names.index(pre + c) for c in "RGB"]
    except ValueError:
        raise SystemExit(f"report: {path}: no layer {layer or 'R,G,B'} (channels {names})")
    return np.ascontiguousarray(np.asarray(data, dtype=np.float32)[:, :, idx])


def tonemap(x):
    """T(x) = (x'/(1+x'))^(1/2.2), x' = max(x, 0): the metrics' tone map."""
    import numpy as np
    x = np.maximum(np.nan_to_num(x, nan=0.0, posinf=1e30), 0.0)
    return (x / (1.0 + x)) ** (1.0 / 2.2)


def pareto(points):
    """Indices of the points (time, psnr) no other point beats on both (lower
    time and higher PSNR), by increasing time."""
    order = sorted(range(len(points)), key=lambda i: (points[i][0], -points[i][1]))
    front, best = [], float("-inf")
    for i in order:
        if points[i][1] > best:
            front.append(i)
            best = points[i][1]
    return front
