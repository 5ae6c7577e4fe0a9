#!/usr/bin/python3
"""The phantom's wall regions as an arteria-estimate region file, and the estimate against
the phantom's truth.

  phantom_regions.py regions TRUTH_JSON SURFACES_H5 OUT_CSV
      one line per surface node: the 1-based region whose core (where the phantom's E is
      the region's own) holds the node's arc length on the reference frame, or 0 (no
      region) in the transitions between cores, where log E blends from one region's value
      to the next and would bias the region it was put in (the phantom's tube is straight
      along z, its midpoint at the origin; nodes beyond the ends belong to the end regions).
  phantom_regions.py compare TRUTH_JSON ESTIMATE_SUMMARY_JSON [--max-error F]
      prints E estimated, its 2-sd band and the truth per region; with --max-error, exits 1
      unless every region is within F (relative) and the stiffest true region is also the
      stiffest estimated one.
"""
import argparse
import json
import sys


def regions(truth_path, surfaces_path, out_path):
    import h5py
    truth = json.load(open(truth_path))
    half = truth["options"]["tube"]["length_mm"] / 2
    with h5py.File(surfaces_path, "r") as f:
        z = f["points"][0, :, 2]
    regs = truth["regions"]
    with open(out_path, "w") as out:
        out.write("region\n")
        for zi in z:
            s = zi + half  # arc length from the inlet
            if s < regs[0]["core_start_mm"]:
                label = 1
            elif s > regs[-1]["core_end_mm"]:
                label = len(regs)
            else:
                label = next((r["index"] + 1 for r in regs
                              if r["core_start_mm"] <= s <= r["core_end_mm"]), 0)
            out.write(f"{label}\n")
    return 0


def compare(truth_path, summary_path, max_error, pv_summary_path=None):
    truth = json.load(open(truth_path))["regions"]
    est = json.load(open(summary_path))["regions"]
    # The pressure-volume test is of the bare tube's material (arteria-pvtest's E at 47 mmHg):
    # the reference for the regions without a strap; a strapped region has none.
    pv = json.load(open(pv_summary_path))["E_at_MPa"] if pv_summary_path else None
    print("region   E estimated [MPa]   2-sd band [MPa]     E true [MPa]   error" +
          ("   E P-V test [MPa]" if pv is not None else ""))
    worst = 0.0
    for r, t in zip(est, truth):
        lo, hi = r["E_2sd_band_MPa"]
        err = r["E_MPa"] / t["E_MPa"] - 1
        worst = max(worst, abs(err))
        pv_cell = "" if pv is None else f"   {'(strapped)' if t['strapped'] else f'{pv:.3f}':>16}"
        print(f"{r['region']:6d}   {r['E_MPa']:17.3f}   [{lo:6.3f}, {hi:6.3f}]   {t['E_MPa']:12.3f}   "
              f"{100 * err:+5.1f}%{pv_cell}")
    if max_error is None:
        return 0
    stiffest_true = max(range(len(truth)), key=lambda i: truth[i]["E_MPa"])
    stiffest_est = max(range(len(est)), key=lambda i: est[i]["E_MPa"])
    ok = worst <= max_error and stiffest_true == stiffest_est and len(est) == len(truth)
    if not ok:
        print(f"FAIL: worst error {100 * worst:.1f}% (bound {100 * max_error:.0f}%), stiffest region "
              f"estimated {stiffest_est + 1}, true {stiffest_true + 1}", file=sys.stderr)
    return 0 if ok else 1


def main():
    ap = argparse.ArgumentParser()
    sub = ap.add_subparsers(dest="cmd", required=True)
    a = sub.add_parser("regions")
    a.add_argument("truth"), a.add_argument("surfaces"), a.add_argument("out")
    b = sub.add_parser("compare")
    b.add_argument("truth"), b.add_argument("summary")
    b.add_argument("--max-error", type=float)
    b.add_argument("--pv-summary", help="arteria-pvtest's summary.json: a column with its E")
    args = ap.parse_args()
    if args.cmd == "regions":
        return regions(args.truth, args.surfaces, args.out)
    return compare(args.truth, args.summary, args.max_error, args.pv_summary)


if __name__ == "__main__":
    sys.exit(main())
