#!/usr/bin/python3
"""Summarises bench/ukernels/measure.sh: per model, the median over rounds of each round's
median frame, and per operator the median over rounds of the sum of its layers' medians.
  summarize.py WORK/meas"""
import csv, glob, statistics as st, re, sys
d = sys.argv[1]
def frame_median(m, v):
    xs = []
    for f in sorted(glob.glob(f"{d}/{v}_{m}_*.prof")):
        t = open(f).read()
        mm = re.search(r"frame: median ([0-9.]+) ms", t)
        if mm: xs.append(float(mm.group(1)))
    return xs
def per_op(m, v):
    # per round: sum of per-layer medians by operator, then the median over rounds
    rounds = []
    for f in sorted(glob.glob(f"{d}/{v}_{m}_*.csv")):
        agg = {}
        for r in csv.DictReader(open(f)):
            if not r["step"].isdigit(): continue
            agg[r["op"]] = agg.get(r["op"], 0.0) + float(r["median_ms"])
        rounds.append(agg)
    ops = sorted(set(k for a in rounds for k in a))
    return {o: st.median([a.get(o, 0.0) for a in rounds]) for o in ops}, len(rounds)
for m in ["rdae16", "deepfocus"]:
    fb, fn = frame_median(m, "base"), frame_median(m, "new")
    print(f"## {m}: frame median of round medians: before {st.median(fb):.1f} ms (rounds {', '.join('%.0f' % x for x in fb)}), "
          f"after {st.median(fn):.1f} ms (rounds {', '.join('%.0f' % x for x in fn)}), {st.median(fb)/st.median(fn):.2f}x")
    ob, nr = per_op(m, "base"); on, _ = per_op(m, "new")
    print("| operator | before ms | after ms | speedup |\n|---|---|---|---|")
    for o in sorted(set(ob) | set(on), key=lambda o: -ob.get(o, 0)):
        b, a = ob.get(o, 0), on.get(o, 0)
        print(f"| {o} | {b:.2f} | {a:.2f} | {b/a if a else float('inf'):.1f}x |")
    print(f"| all layers (sum of medians) | {sum(ob.values()):.1f} | {sum(on.values()):.1f} | {sum(ob.values())/sum(on.values()):.2f}x |")
    print()
