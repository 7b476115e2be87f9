"""The README's generated passages equal what the committed results they cite give (issue 25 part 5):
validation/readme_numbers.py builds each from the committed files; a report regenerated without the README, or
a number edited by hand, fails here."""

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
spec = importlib.util.spec_from_file_location("readme_numbers", ROOT / "validation" / "readme_numbers.py")
rn = importlib.util.module_from_spec(spec)
spec.loader.exec_module(rn)


def test_every_generated_passage_of_the_readme_matches_its_committed_results():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    names = [m.group("name") for m in rn._BLOCK.finditer(text)]
    assert set(names) >= {"lv_realistic_periodicity", "lv_realistic_residence"}
    _, changed = rn.render(text)
    assert changed == [], f"README passages differ from their committed results: {changed}; run " \
                          "python validation/readme_numbers.py"


def test_a_hand_edited_number_is_caught():
    import re

    text = (ROOT / "README.md").read_text(encoding="utf-8")
    m = next(m for m in rn._BLOCK.finditer(text) if m.group("name") == "lv_realistic_residence")
    d = re.search(r"\d", m.group("body"))  # the passage's first digit, changed by one
    at = m.start("body") + d.start()
    edited = text[:at] + str((int(d.group()) + 1) % 10) + text[at + 1:]
    assert rn.render(edited)[1] == ["lv_realistic_residence"]


def test_an_unknown_passage_is_an_error():
    with pytest.raises(KeyError, match="unknown generated passage 'nope'"):
        rn.render("<!-- numbers:nope -->\nx\n<!-- /numbers -->")
