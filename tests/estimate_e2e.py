#!/usr/bin/python3
"""End-to-end checks of arteria-estimate on arteria-phantom outputs.

usage: estimate_e2e.py MODE BIN_DIR WORK_DIR
  truth     estimate on the phantom's truth surfaces: E per region within 10% of truth.json,
            the strapped region found stiffer; output files complete.
  engines   serial, threads and (if built) MPI give byte-identical theta.csv.
  restart   2 cycles in one run == 1 cycle, then --init-from for the 2nd (bit-identical).
  badinput  exit code 2 and one line for non-overlapping times, a region with no nodes,
            a non-positive-definite prior, a missing file, an unknown option.
"""
import json
import os
import shutil
import subprocess
import sys

import numpy as np

mode, bin_dir, work = sys.argv[1], sys.argv[2], sys.argv[3]
shutil.rmtree(work, ignore_errors=True)
os.makedirs(work)
phantom_dir = os.path.join(work, "phantom")


def run(args, expect=0):
    p = subprocess.run(args, capture_output=True, text=True)
    if p.returncode != expect:
        sys.exit(f"{' '.join(args)}: exit {p.returncode}, expected {expect}\n{p.stdout}\n{p.stderr}")
    return p


def estimate(out, *extra, expect=0):
    return run([os.path.join(bin_dir, "arteria-estimate"), "--surfaces",
                os.path.join(phantom_dir, "truth_surfaces.h5"), "--pressure",
                os.path.join(phantom_dir, "pressure.csv"), "--out", os.path.join(work, out),
                "--quiet", *extra], expect)


run([os.path.join(bin_dir, "arteria-phantom"), "--out", phantom_dir, "--quiet"])
truth = json.load(open(os.path.join(phantom_dir, "truth.json")))
regions = truth["regions"]
K = len(regions)

if mode == "truth":
    estimate("est", "--regions", str(K))
    out = os.path.join(work, "est")
    for f in ["theta.csv", "regions.csv", "estimation.png", "checkpoint.h5", "summary.json",
              "config.json", "log.txt"]:
        assert os.path.getsize(os.path.join(out, f)) > 0, f
    assert not [f for f in os.listdir(out) if f.startswith(".partial")]
    summary = json.load(open(os.path.join(out, "summary.json")))
    est = [r["E_MPa"] for r in summary["regions"]]
    true = [r["E_MPa"] for r in regions]
    for k, (e, t) in enumerate(zip(est, true)):
        print(f"region {k + 1}: E = {e:.4f} MPa, truth {t:.4f} MPa, error {100 * (e / t - 1):+.2f}%")
        assert abs(e / t - 1) < 0.10, (k, e, t)
    strapped = [k for k, r in enumerate(regions) if r["strapped"]]
    free = [k for k, r in enumerate(regions) if not r["strapped"]]
    assert strapped and min(est[k] for k in strapped) > 1.5 * max(est[k] for k in free)
    # Nodes in the transitions between region cores put in no region (label 0): the bias of
    # the blended stiffness goes (measured: +0.0, +0.1, +0.1, +0.1, -2.2%; with the
    # equal slabs above the strapped region reads -4.9%).
    labels = os.path.join(work, "regions.csv")
    run([sys.executable, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..",
                                      "scripts", "phantom_regions.py"), "regions",
         os.path.join(phantom_dir, "truth.json"), os.path.join(phantom_dir, "truth_surfaces.h5"),
         labels])
    column = np.loadtxt(labels, skiprows=1, dtype=int)
    assert (column == 0).any() and set(column) == set(range(K + 1)), sorted(set(column))
    estimate("cores", "--region-file", labels)
    summary = json.load(open(os.path.join(work, "cores", "summary.json")))
    assert summary["nodes_in_no_region"] == int((column == 0).sum())
    for k, (r, t) in enumerate(zip(summary["regions"], true)):
        error = r["E_MPa"] / t - 1
        print(f"cores, region {k + 1}: E = {r['E_MPa']:.4f} MPa, error {100 * error:+.2f}%")
        assert abs(error) < (0.03 if k in strapped else 0.01), (k, r["E_MPa"], t)
    # Every node in no region is refused with one line.
    zeros = os.path.join(work, "zeros.csv")
    with open(zeros, "w") as f:
        f.write("region\n" + "0\n" * len(column))
    p = estimate("zeros", "--region-file", zeros, expect=2)
    assert len(p.stderr.strip().splitlines()) == 1 and "every label is 0" in p.stderr, p.stderr
    theta = np.genfromtxt(os.path.join(out, "theta.csv"), delimiter=",", names=True)
    assert len(theta) == summary["filter"]["steps"] and np.all(theta["analysed"] == 1)

elif mode == "engines":
    estimate("serial", "--regions", str(K), "--engine", "serial")
    estimate("threads", "--regions", str(K), "--engine", "threads", "--workers", "2")
    ref = open(os.path.join(work, "serial", "theta.csv"), "rb").read()
    assert open(os.path.join(work, "threads", "theta.csv"), "rb").read() == ref, "threads differ"
    mpirun = shutil.which("mpirun")
    if mpirun:
        run([mpirun, "--allow-run-as-root", "--oversubscribe", "-np", "2",
             os.path.join(bin_dir, "arteria-estimate"), "--surfaces",
             os.path.join(phantom_dir, "truth_surfaces.h5"), "--pressure",
             os.path.join(phantom_dir, "pressure.csv"), "--regions", str(K), "--engine", "mpi",
             "--out", os.path.join(work, "mpi"), "--quiet"])
        assert open(os.path.join(work, "mpi", "theta.csv"), "rb").read() == ref, "mpi differs"
        print("serial, threads and mpi: identical theta.csv")
    else:
        print("serial and threads: identical theta.csv (no mpirun)")

elif mode == "restart":
    estimate("two", "--regions", str(K), "--cycles", "2")
    estimate("one", "--regions", str(K), "--cycles", "1")
    estimate("again", "--regions", str(K), "--cycles", "1", "--init-from", os.path.join(work, "one"))
    a = json.load(open(os.path.join(work, "two", "summary.json")))["regions"]
    b = json.load(open(os.path.join(work, "again", "summary.json")))["regions"]
    for ra, rb in zip(a, b):
        assert ra["theta"] == rb["theta"] and ra["sd"] == rb["sd"], (ra, rb)
    print("restarted run identical to the uninterrupted one")

elif mode == "badinput":
    # Surfaces and pressures that do not overlap in time.
    import h5py
    late = os.path.join(work, "late.h5")
    shutil.copy(os.path.join(phantom_dir, "truth_surfaces.h5"), late)
    with h5py.File(late, "r+") as f:
        f["time"][...] = f["time"][...] + 100.0
    cases = [
        (["--surfaces", late, "--pressure", os.path.join(phantom_dir, "pressure.csv"),
          "--regions", str(K)], "do not overlap"),
        (["--surfaces", os.path.join(phantom_dir, "truth_surfaces.h5"), "--pressure",
          os.path.join(phantom_dir, "pressure.csv"), "--regions", "100000"], "no wall nodes"),
        (["--surfaces", os.path.join(phantom_dir, "truth_surfaces.h5"), "--pressure",
          os.path.join(phantom_dir, "pressure.csv"), "--regions", str(K), "--prior-var", "-1"],
         "positive definite"),
        (["--surfaces", os.path.join(work, "missing.h5"), "--pressure",
          os.path.join(phantom_dir, "pressure.csv"), "--regions", str(K)], "missing.h5"),
        (["--surfaces", os.path.join(phantom_dir, "truth_surfaces.h5"), "--pressure",
          os.path.join(phantom_dir, "pressure.csv"), "--regions", str(K), "--bogus"], "bogus"),
    ]
    for i, (args, needle) in enumerate(cases):
        out = os.path.join(work, f"bad{i}")
        p = run([os.path.join(bin_dir, "arteria-estimate"), *args, "--out", out, "--quiet"], 2)
        lines = p.stderr.strip().splitlines()
        assert len(lines) == 1 and needle in lines[0], (args, p.stderr)
        assert not os.path.exists(os.path.join(out, "summary.json"))
        print("exit 2:", lines[0])
else:
    sys.exit(f"unknown mode {mode}")
