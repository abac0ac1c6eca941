"""A model file that is not one (junk, a zip that is no npz, an npz of something else, a
missing file) is one clear error in `swarm solve`, never a traceback."""
from __future__ import annotations

import numpy as np
import pytest

from swarm.cli import main


@pytest.fixture(scope="module")
def problem_file(tmp_path_factory: pytest.TempPathFactory) -> str:
    path = tmp_path_factory.mktemp("p") / "p.json"
    assert main(["snapshot", "--scenario", "default", "--robots", "17", "--seed", "1",
                 "--step", "5", "-o", str(path)]) == 0
    return str(path)


def _write(kind: str, path) -> None:
    if kind == "junk":
        path.write_text("not a model")
    elif kind == "zip":
        path.write_bytes(b"PK\x03\x04garbage")
    elif kind == "other npz":
        np.savez(path, a=np.zeros(2))


@pytest.mark.parametrize("kind", ["junk", "zip", "other npz", "missing"])
def test_a_bad_model_file_is_one_line(problem_file, tmp_path, capsys, kind):
    model = tmp_path / "m.npz"
    _write(kind, model)
    capsys.readouterr()
    assert main(["solve", problem_file, "--algo", "nac", "--model", str(model)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot load the NAC model" in err[0]
