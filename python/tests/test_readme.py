"""The README's Python example runs as written (from the repository root) and its printed
claims hold."""

import contextlib
import io
import os
import re

import pytest

from conftest import ROOT, optional


def test_readme_python_example_runs():
    optional("control", "SIGHTLINE_REQUIRE_CONTROL")
    text = (ROOT / "README.md").read_text()
    section = text.split("## Python: the `sightline` package", 1)[1]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    out = io.StringIO()
    cwd = os.getcwd()
    os.chdir(ROOT)
    try:
        with contextlib.redirect_stdout(out):
            exec(compile(code, "README.md", "exec"), {})
    finally:
        os.chdir(cwd)
    lines = out.getvalue().splitlines()
    assert lines[0].startswith("True "), lines
    certified, gamma = lines[1].split()
    assert certified == "True" and float(gamma) == pytest.approx(0.135324, abs=1e-6)
    assert float(lines[2]) < 1e-9
