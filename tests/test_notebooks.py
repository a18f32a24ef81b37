"""The walk-through notebook runs top to bottom (nbclient, a fresh kernel)."""

from __future__ import annotations

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))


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
    assert "'converged': True" in text
    # Section 5: the fast servo's plain IBVS leaves the image; its planned run does not.
    lines = text.splitlines()
    direct = next(line for line in lines if line.startswith("direct + true, fast servo"))
    planned = next(line for line in lines if line.startswith("planned + rls, fast servo"))
    assert "fov_exit True" in direct and "fov_exit False" in planned
