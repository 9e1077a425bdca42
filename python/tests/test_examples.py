"""The examples run: the quickstart and sensitivity notebooks (executed cell by cell) and the
closed-loop controller script."""

import json
import pathlib
import subprocess
import sys

import nbformat
from nbclient import NotebookClient

EXAMPLES = pathlib.Path(__file__).resolve().parents[1] / "examples"


def test_quickstart_notebook_executes(monkeypatch):
    # The CPU backend keeps the suite cheap (on lavapipe the notebook takes minutes);
    # test_gpu.py covers the package on the GPU backend.
    monkeypatch.setenv("SKINSWARM_BACKEND", "cpu")
    nb = nbformat.read(EXAMPLES / "quickstart.ipynb", as_version=4)
    # Run where it lives (it finds scenarios/ from there); errors in any cell raise.
    NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(EXAMPLES)}}).execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    # Three figures: the metrics (two panels), the frame, the sweep (two panels).
    assert len(images) == 3, [o.get("output_type") for o in outputs]
    text = "".join(o.get("text", "") for o in outputs if o.get("output_type") == "stream")
    assert "125 members" in text and "final DSR 1.0" in text


def test_controller_script_steers_the_threats():
    p = subprocess.run(
        [sys.executable, str(EXAMPLES / "steer_threats.py"), "--steps", "300"],
        capture_output=True, text=True, check=False, timeout=600,
    )
    assert p.returncode == 0, p.stderr
    lines = {l.split(":")[0].strip(): l for l in p.stdout.splitlines() if ":" in l}
    approach = {k: float(lines[k].split("closest approach")[1].split()[0]) for k in ("uncontrolled", "steered")}
    # Uncontrolled, the swarm comes within ~18 of the defense's centre (the barrier stops
    # it); pushed sideways within 150 of it, it passes ~59 away: at least twice as far.
    assert approach["steered"] > 2 * approach["uncontrolled"], p.stdout


def test_sensitivity_notebook_gives_the_inert_key_zero_indices(monkeypatch):
    # Test mode: N = 16 base samples (128 runs per scenario, seconds on the CPU backend).
    monkeypatch.setenv("SKINSWARM_BACKEND", "cpu")
    monkeypatch.setenv("SKINSWARM_SENSITIVITY_TEST", "1")
    nb = nbformat.read(EXAMPLES / "sensitivity.ipynb", as_version=4)
    NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(EXAMPLES)}}).execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    text = "".join(o.get("text", "") for o in outputs if o.get("output_type") == "stream")
    # The notebook proved the key inert (bit-identical metrics and state) on both scenarios.
    assert text.count("metrics bit-identical True, final state bit-identical True") == 2
    assert sum("image/png" in o.get("data", {}) for o in outputs) == 1
    line = next(l for l in text.splitlines() if l.startswith("INDICES_JSON "))
    data = json.loads(line[len("INDICES_JSON "):])
    j = data["names"].index(data["inert"])
    assert data["results"], "no claim varied over the design"
    for claim, r in data["results"].items():
        # The key the model never reads: zero within the 95% confidence interval.
        assert abs(r["S1"][j]) <= r["S1_conf"][j] and abs(r["ST"][j]) <= r["ST_conf"][j], claim
    # ... while the design is not degenerate: some parameter's total index is clearly above zero
    # (defense.v_max on CT: the speed limit sets how fast the rings form).
    assert any(st - c > 0 for r in data["results"].values() for st, c in zip(r["ST"], r["ST_conf"]))
