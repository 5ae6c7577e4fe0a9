"""The bad-input contract of the tools, checked the same way everywhere: each case must end
with exit code 2, exactly one stderr line naming the error, and nothing written into its
output directory."""
import os
import subprocess


def refusal_failures(tool, cases, work):
    """Runs `tool *args --out WORK/out_NAME --quiet` for each (name, args) of `cases` and
    returns the broken promises, one message each (empty: all refused properly)."""
    failures = []
    for name, args in cases.items():
        out = os.path.join(work, "out_" + name.replace(" ", "_"))
        run = subprocess.run([tool, *args, "--out", out, "--quiet"], capture_output=True, text=True)
        lines = run.stderr.strip().splitlines()
        print(f"{name}: exit {run.returncode}: {run.stderr.strip()}")
        if run.returncode != 2:
            failures.append(f"{name}: exit code {run.returncode}, expected 2")
        if len(lines) != 1 or "error" not in lines[0]:
            failures.append(f"{name}: expected one error line, got {lines}")
        if os.path.exists(out) and os.listdir(out):
            failures.append(f"{name}: wrote {os.listdir(out)}")
    return failures
