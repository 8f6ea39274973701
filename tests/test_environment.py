"""lib/train/admin/environment.py: the local.py that create_default_local_file.py writes, read back, and bad ones."""
from __future__ import annotations

from pathlib import Path

import pytest

from lib.train.admin.environment import make_settings, read_local_paths, render_local_file
from lib.utils.errors import ConfigError


def test_a_written_local_file_reads_back_as_its_settings(tmp_path: Path) -> None:
    settings = make_settings(tmp_path, tmp_path / "datasets", tmp_path / "out")
    local = tmp_path / "local.py"
    local.write_text(render_local_file(settings))
    paths = read_local_paths(local)
    assert Path(paths["synth_ir_dir"]) == tmp_path.resolve() / "datasets" / "synth_ir"
    assert Path(paths["save_dir"]) == tmp_path.resolve() / "out"


@pytest.mark.parametrize("source, message", [
    ("PATHS = {\n", "does not run"),
    ("PATHS = ['data']\n", "PATHS must be a dict"),
    ("X = 1\n", "PATHS must be a dict"),
    ("PATHS = {'synth_dir': 'data/synth_ir'}\n", "unknown PATHS key"),
    ("PATHS = {'save_dir': 3}\n", r"PATHS\['save_dir'\] must be a path"),
])
def test_a_bad_local_file_is_named_in_a_one_line_error(tmp_path: Path, source: str, message: str) -> None:
    local = tmp_path / "local.py"
    local.write_text(source)
    with pytest.raises(ConfigError, match=message) as caught:
        read_local_paths(local)
    assert str(local) in str(caught.value) and "\n" not in str(caught.value)
