"""The README's measured numbers equal the benchmark result files, and the documentation
cites only what is in the repository.

References: the result files under benchmarks/ (``benchmarks/readme_numbers.py`` lists which
README sentence holds which number), and docs/physics.md's own section headings.
"""

import importlib.util
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _readme_numbers():
    spec = importlib.util.spec_from_file_location("readme_numbers", ROOT / "benchmarks" / "readme_numbers.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["readme_numbers"] = mod  # dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod


def test_readme_numbers_match_result_files():
    mod = _readme_numbers()
    for doc in mod.DOCS:
        _, problems = mod.apply((ROOT / doc).read_text(), doc)
        assert not problems, f"{doc} disagrees with the result files (run benchmarks/readme_numbers.py):\n" + "\n".join(problems)


def test_check_detects_a_changed_number():
    # the check is load-bearing: a README with one number altered is reported
    mod = _readme_numbers()
    text = mod.README.read_text()
    altered = text.replace("1.83-1.92x faster than LAMMPS", "1.73-1.92x faster than LAMMPS", 1)
    assert altered != text
    fixed, problems = mod.apply(altered)
    assert len(problems) == 1 and "1.73" in problems[0]
    assert fixed == text  # rewriting restores the measured value


# a brief outside the repository, and this machine's paths (spelled in pieces so that this
# file does not contain them itself: `git grep` for them stays empty)
FORBIDDEN = ("PHY" "SICS.md", "../sha" "red")
ABSOLUTE = r"(?<![\w.~])/" + "wo" + "rk/"


def _docs_files():
    for top in ("README.md", "src", "tests", "notebooks", "fits", "benchmarks", "docs"):
        p = ROOT / top
        files = [p] if p.is_file() else [f for f in p.rglob("*") if f.suffix in (".py", ".md", ".toml")]
        yield from (f for f in files if f.is_file() and "__pycache__" not in f.parts)


def test_documentation_cites_docs_physics_with_existing_anchors():
    # no citation of a file outside the repository, no absolute path of one machine, and every
    # anchor cited into docs/physics.md names one of its headings (GitHub's slug rule)
    physics = (ROOT / "docs" / "physics.md").read_text()
    anchors = {re.sub(r"[^a-z0-9 -]", "", h.lower()).replace(" ", "-") for h in re.findall(r"^#+ (.+)$", physics, re.M)}
    for f in _docs_files():
        text = f.read_text(errors="replace")
        for name in FORBIDDEN:
            assert name not in text, (f, name)
        assert not re.search(ABSOLUTE, text), f
        for a in re.findall(r"physics\.md#([a-z0-9-]+)", text):
            assert a in anchors, (f, a)
    for a in re.findall(r"\]\(#([a-z0-9-]+)\)", physics):
        assert a in anchors, ("docs/physics.md", a)
