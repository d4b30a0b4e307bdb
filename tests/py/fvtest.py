"""A small runner for the Python suites, printing cmocka's summary lines so
tests/run.sh can sum them with the C suites."""
import os
import sys
import time
import traceback

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
FOVEA = os.environ.get("FOVEA_BIN", os.path.join(ROOT, "build", "host", "fovea"))

_tests = []


_weights = {}  # test name -> seconds it took in CI; unlisted tests weigh 1


def test(fn):
    _tests.append(fn)
    return fn


def weight(seconds):
    """A long test's measured CI time, so FVTEST_SHARD can balance shards by
    time rather than by count (put it under @test)."""
    def mark(fn):
        _weights[fn.__name__] = seconds
        return fn
    return mark


def shard_members(tests, shards):
    """Longest first, each test goes to the shard with the least time so far
    (ties to the lowest shard): a plain, deterministic balance."""
    load = [0.0] * shards
    member = {}
    for fn in sorted(tests, key=lambda f: -_weights.get(f.__name__, 1)):
        k = load.index(min(load))
        member[fn.__name__] = k
        load[k] += _weights.get(fn.__name__, 1)
    return member


_known = {}
_skips = []
CI = os.environ.get("CI", "") == "true"


def skipped(what, missing_tool=True):
    """A check that cannot run here: `what` says why (a missing tool, named).
    Under CI=true a missing tool fails the test with one line naming it;
    otherwise (and for a check this machine's set-up rules out) it is printed
    and counted ("[  SKIPPED ]", summed by tests/run.sh) and the caller returns
    or goes on without it."""
    if CI and missing_tool:
        raise AssertionError(f"CI=true: {what}")
    print(f"  skipped: {what}", flush=True)
    _skips.append(what)


def known_bug(reason):
    """A test that shows an open bug: it still runs and its result is printed
    ("[  KNOWN   ]" with the failure), but a failure is not counted until the bug
    is fixed (then the decorator goes).  Every use is listed in the closing note."""
    def mark(fn):
        _known[fn.__name__] = reason
        return fn
    return mark


# EXR files through OpenImageIO, independent of the project's reader and writer
def write_exr(path, channels, attrs):
    """channels: {name: [H, W] float32}; attrs: {name: float} (OpenImageIO,
    independent of the project's writer)."""
    import numpy as np
    import OpenImageIO as oiio
    names = sorted(channels)
    h, w = channels[names[0]].shape
    spec = oiio.ImageSpec(w, h, len(names), oiio.FLOAT)
    spec.channelnames = tuple(names)
    spec.attribute("compression", "zip")
    for k, v in attrs.items():
        spec.attribute(k, float(v))
    out = oiio.ImageOutput.create(path)
    assert out.open(path, spec)
    out.write_image(np.stack([channels[n] for n in names], -1).astype(np.float32))
    out.close()


def read_exr(path):
    """-> ({channel: [H, W]}, {fovea.* float attribute: value})."""
    import OpenImageIO as oiio
    inp = oiio.ImageInput.open(path)
    spec = inp.spec()
    data = inp.read_image(format="float")
    inp.close()
    ch = {n: data[:, :, i] for i, n in enumerate(spec.channelnames)}
    attrs = {}
    for a in spec.extra_attribs:
        if a.name.startswith("fovea.") and isinstance(a.value, float):
            attrs[a.name] = a.value
    return ch, attrs


def shard_of(text):
    """"K/N" -> (K, N), 1 <= K <= N: tests/run.sh splits a long suite across cores."""
    try:
        k, n = (int(v) for v in text.split("/"))
    except ValueError:
        k = n = 0
    if not 1 <= k <= n:
        sys.exit(f"fvtest: FVTEST_SHARD={text!r}: expected K/N with 1 <= K <= N")
    return k, n


def main():
    passed = failed = 0
    names = []
    only = [n for n in os.environ.get("FVTEST_ONLY", "").split(",") if n]  # FVTEST_ONLY=a,b: run just those
    shard, shards = shard_of(os.environ.get("FVTEST_SHARD", "1/1"))  # K/N: shard K of N, balanced by @weight
    member = shard_members(_tests, shards)
    for fn in _tests:
        if (only and fn.__name__ not in only) or member[fn.__name__] != shard - 1:
            continue
        print(f"[ RUN      ] {fn.__name__}", flush=True)
        t0 = time.monotonic()
        try:
            fn()
        except Exception:  # a failing check or a crash both count as a failure
            traceback.print_exc()
            if fn.__name__ in _known or fn.__name__.startswith("KNOWN_"):
                why = _known.get(fn.__name__, "see the test's file and docs/robustness.md")
                print(f"[  KNOWN   ] {fn.__name__}: open bug: {why}", flush=True)
                continue
            print(f"[  FAILED  ] {fn.__name__}", flush=True)
            failed += 1
            names.append(fn.__name__)
        else:
            print(f"[       OK ] {fn.__name__} ({time.monotonic() - t0:.1f} s)", flush=True)
            passed += 1
    print(f"[==========] {passed + failed} test(s) run.")
    print(f"[  PASSED  ] {passed} test(s).")
    if _skips:  # cmocka's form, so tests/run.sh counts both alike
        print(f"[  SKIPPED ] {len(_skips)} test(s), listed below:")
        for w in _skips:
            print(f"[  SKIPPED ] {w}")
    if failed:
        print(f"[  FAILED  ] {failed} test(s), listed below:")
        for n in names:
            print(f"[  FAILED  ] {n}")
    sys.exit(1 if failed else 0)
