"""The examples run: the quickstart notebook (executed cell by cell) and the
closed-loop controller script."""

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
