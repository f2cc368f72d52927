"""
Run every notebook in ``notebooks/`` top to bottom at its small budget and save it with its outputs.

    python benchmarks/execute_notebooks.py     # or: make notebooks

Standard-error streams (progress bars, warnings) and execution timings are dropped, so the committed
notebooks keep small outputs (tens of kB each). Files the notebooks write go to a temporary folder.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import nbformat
from nbclient import NotebookClient

NOTEBOOKS = Path(__file__).resolve().parent.parent / "notebooks"


def main() -> None:
    with tempfile.TemporaryDirectory() as workdir:
        for path in sorted(NOTEBOOKS.glob("*.ipynb")):
            notebook = nbformat.read(path, as_version=4)
            NotebookClient(notebook, timeout=600, kernel_name="python3", resources={"metadata": {"path": workdir}}).execute()
            for cell in notebook.cells:
                if cell.cell_type == "code":
                    cell.outputs = [out for out in cell.outputs if not (out.output_type == "stream" and out.name == "stderr")]
                    cell.metadata.pop("execution", None)
            nbformat.write(notebook, path)
            print(f"{path.name}: {path.stat().st_size / 1000:.0f} kB", flush=True)


if __name__ == "__main__":
    main()
