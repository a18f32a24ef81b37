"""The notebooks run top to bottom (nbclient, a fresh kernel) and show what they say."""

from __future__ import annotations

import ast
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))


def _check_walkthrough(text: str) -> None:
    assert "'converged': True" in text
    # Section 4: plain IBVS leaves the image (Fig. 7a), the planned run does not; section 5:
    # with PUMA-like limits plain IBVS stays in view.
    lines = text.splitlines()
    planned = next(line for line in lines if line.startswith("planned + rls (the paper)"))
    direct = next(line for line in lines if line.startswith("direct + true "))
    limited = next(line for line in lines if line.startswith("direct + true, PUMA limits"))
    assert "fov_exit False" in planned and "converged True" in planned
    assert "fov_exit True" in direct
    assert "fov_exit False" in limited and "converged True" in limited
    # Section 6: on the random tasks the planned runs stay in view more often than plain IBVS.
    tally = next(line for line in lines if line.startswith("converged in view:"))
    counts = ast.literal_eval(tally.split(":", 1)[1].strip())
    assert counts["planned+broyden"] > counts["direct+true"]


def _check_planner_on_your_images(text: str) -> None:
    assert "refused: the gripper points are coplanar" in text
    planned = [line for line in text.splitlines() if line.startswith("pose ")]
    assert len(planned) == 3
    largest = next(line for line in text.splitlines() if line.startswith("largest angle error"))
    assert float(largest.split(":")[1].split()[0]) < 3.0  # deg, against OpenCV's calibration


CHECKS = {
    "walkthrough.ipynb": _check_walkthrough,
    "planner_on_your_images.ipynb": _check_planner_on_your_images,
}


def test_every_notebook_has_its_checks() -> None:
    assert sorted(CHECKS) == sorted(path.name for path in NOTEBOOKS)


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda path: path.name)
def test_notebook_runs(path: Path, tmp_path: Path) -> None:
    notebook = nbformat.read(path, as_version=4)
    NotebookClient(
        notebook,
        timeout=300,
        kernel_name="python3",
        resources={"metadata": {"path": str(tmp_path)}},
    ).execute()
    outputs = [o for cell in notebook.cells if cell.cell_type == "code" for o in cell.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    text = "".join(o.get("text", "") for o in outputs if o.output_type == "stream")
    CHECKS[path.name](text)
