"""Every measured figure the docs link to its results file says what that file holds."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from swarm.bench import figures
from swarm.cli import main
from swarm.errors import SwarmError

ROOT = Path(__file__).resolve().parents[3]


def test_every_linked_figure_in_the_docs_is_its_json_value():
    found, bad = figures.check(figures.docs(ROOT))
    assert not bad, "\n".join(map(str, bad))
    assert len(found) >= 20  # the docs do tie their figures to the results


@pytest.mark.parametrize(("value", "like", "want"), [
    (0.66484, "0.665", "0.665"), (14182, "14,182", "14,182"), (5.12, "+5.1", "+5.1"),
    (-25.04, "−25.0", "−25.0"), (-25.04, "-25.0", "-25.0"), (0.8873, "88.7%", "88.7%"),
    (-0.00001, "+0.00", "+0.00"), (-0.0004, "0.000", "0.000"), (3, "3", "3"),
    (1234567.8, "1,234,568", "1,234,568")])
def test_a_figure_is_written_in_the_form_of_its_text(value, like, want):
    assert figures.render(value, like) == want


def test_paths_walk_keys_indices_and_selections():
    data = {"runs": [{"algo": "ks2", "u": [1.0, 2.0]}, {"algo": "nac", "u": [3.0, 4.5]}]}
    assert figures.lookup(data, "runs/algo=nac/u/1") == 4.5
    assert figures.lookup(data, "runs/0/u/-1") == 2.0
    for path, why in (("runs/algo=rl/u", "no element"), ("runs/2", "not an index"),
                      ("jobs", "no key"), ("runs/0/algo/x", "goes past")):
        with pytest.raises(SwarmError, match=why):
            figures.lookup(data, path)
    assert figures.value_of({"t": {"median_s": 0.0097}}, "t/median_s *1000") == pytest.approx(9.7)
    with pytest.raises(SwarmError, match="not a factor"):
        figures.value_of({"t": 1.0}, "t *ms")
    with pytest.raises(SwarmError, match="not a finite number"):
        figures.render("ks2", "1.0")


def _checkout(tmp_path: Path, text: str) -> Path:
    (tmp_path / "docs" / "results").mkdir(parents=True)
    (tmp_path / "docs" / "results" / "r.json").write_text(json.dumps(
        {"summary": {"nac": {"top1": 0.66484, "msgs": 14182}}}))
    (tmp_path / "docs" / "page.md").write_text(text)
    (tmp_path / "README.md").write_text(
        "See [14,182](docs/results/r.json \"summary/nac/msgs\") messages.\n")
    return tmp_path


def test_a_changed_number_fails_the_check_and_fix_writes_it_again(tmp_path, capsys):
    root = _checkout(tmp_path, "# Page\n\nInit top-1 is [0.665](results/r.json "
                               "\"summary/nac/top1\") on validation.\n")
    assert main(["bench", "figures", "--root", str(root)]) == 0
    assert "2 linked figures in 2 docs, 0 that disagree" in capsys.readouterr().out
    page = root / "docs" / "page.md"
    page.write_text(page.read_text().replace("[0.665]", "[0.675]"))  # one digit changed
    assert main(["bench", "figures", "--root", str(root)]) == 1
    out = capsys.readouterr().out
    assert f"{page}:3: '0.675' (r.json summary/nac/top1): the JSON says 0.665" in out
    assert main(["bench", "figures", "--root", str(root), "--fix"]) == 0
    assert "[0.665](results/r.json" in page.read_text()
    assert "rewrote 1 figures" in capsys.readouterr().out


def test_a_link_to_a_missing_file_or_path_is_named(tmp_path):
    root = _checkout(tmp_path, "[1.0](results/gone.json \"a\") and [2](results/r.json "
                               "\"summary/ks2/top1\")\n")
    _, bad = figures.check(figures.docs(root))
    assert [(m.figure.text, "no results file" in m.reason or "no key" in m.reason)
            for m in bad] == [("1.0", True), ("2", True)]
