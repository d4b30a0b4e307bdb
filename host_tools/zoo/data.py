"""Reading the zoo's EXR data (host_tools/datagen output) into numpy / torch.

Denoising sequence directory (seq_<seed>/frame_<k>.exr):
  load_sequence(dir) -> dict of float32 arrays, each [T, C, H, W]:
    color[3] albedo[3] normal[3] depth[1] roughness[1] reference[3]
DeepFocus view file (view_<seed>_f<k>.exr):
  load_focus_view(path) -> dict color[3,H,W] depth[1,H,W] reference[3,H,W],
    focus, aperture (floats)

Parsed sequences are cached as .npz next to a cache key (mtime + size) under
data/cache/ so training does not re-decode EXR every epoch.
"""
import glob
import hashlib
import os

import numpy as np
import OpenImageIO as oiio

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
CACHE = os.path.join(ROOT, "data", "cache")

DENOISE_LAYERS = [("color", "RGB"), ("albedo", "RGB"), ("normal", "XYZ"), ("depth", "Z"),
                  ("roughness", "Y"), ("reference", "RGB")]
FOCUS_LAYERS = [("color", "RGB"), ("depth", "Z"), ("reference", "RGB")]


def read_exr(path):
    inp = oiio.ImageInput.open(path)
    if inp is None:
        raise RuntimeError(f"{path}: {oiio.geterror()}")
    spec = inp.spec()
    px = inp.read_image(format="float")
    inp.close()
    chans = {n: px[:, :, i] for i, n in enumerate(spec.channelnames)}
    attrs = {}
    for p in spec.extra_attribs:
        if str(p.type) in ("float", "double"):
            attrs[p.name] = float(p.value)
    return chans, attrs


def layers(chans, spec, path):
    out = {}
    for name, comps in spec:
        keys = [f"{name}.{c}" for c in comps]
        miss = [k for k in keys if k not in chans]
        if miss:
            raise KeyError(f"{path}: missing channels {miss}")
        out[name] = np.stack([chans[k] for k in keys], 0).astype(np.float32)
    return out


def sequence_frames(seq_dir):
    return sorted(glob.glob(os.path.join(seq_dir, "frame_*.exr")))


def load_sequence(seq_dir, use_cache=True):
    files = sequence_frames(seq_dir)
    if not files:
        raise FileNotFoundError(f"no frames in {seq_dir}")
    key = hashlib.sha1(("|".join(f"{f}:{os.path.getmtime(f)}:{os.path.getsize(f)}" for f in files))
                       .encode()).hexdigest()[:16]
    cpath = os.path.join(CACHE, f"{os.path.basename(os.path.normpath(seq_dir))}_{key}.npz")
    if use_cache and os.path.exists(cpath):
        z = np.load(cpath)
        return {k: z[k].astype(np.float32) for k in z.files}
    per = [layers(read_exr(f)[0], DENOISE_LAYERS, f) for f in files]
    seq = {k: np.stack([p[k] for p in per], 0) for k in per[0]}
    if use_cache:
        os.makedirs(CACHE, exist_ok=True)
        tmp = cpath + ".tmp.npz"
        np.savez(tmp, **{k: v.astype(np.float16) if k != "depth" else v for k, v in seq.items()})
        os.replace(tmp, cpath)
        seq = {k: (v.astype(np.float16).astype(np.float32) if k != "depth" else v) for k, v in seq.items()}
    return seq


def load_focus_view(path):
    chans, attrs = read_exr(path)
    v = layers(chans, FOCUS_LAYERS, path)
    v["focus"] = attrs["fovea.focus_distance"]
    v["aperture"] = attrs["fovea.aperture_radius"]
    return v


def list_sequences(root):
    """Finished sequences (render.py writes meta.json last)."""
    return sorted(d for d in glob.glob(os.path.join(root, "seq_*"))
                  if os.path.exists(os.path.join(d, "meta.json")) and sequence_frames(d))


def list_focus_views(root):
    """Files of finished views (render.py writes view_<seed>.json last)."""
    return sorted(f for f in glob.glob(os.path.join(root, "view_*_f*.exr"))
                  if os.path.exists(f.rsplit("_f", 1)[0] + ".json"))
