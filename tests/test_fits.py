"""fits/: the regeneration pipeline (fits/make_fits.py, fits_report.py) without simulating.

* fits/README.md is what fits_report writes from fits/results.json (and the old law's rows), so
  the committed tables and findings are the committed fits, not hand edits;
* a finished run is kept and a scene that is another under a second name (paper-fig3-rn0.95 =
  paper-fig2-rtm0.4 = paper-fig3-mu0.5) is copied, never re-simulated;
* vmapped soft-sphere batches hold scenes of one N whose default contact times are within the
  stated 10% (a batch runs at its smallest t_n, so that bounds the extra cost per scene).
"""

import json
import shutil
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
FITS = REPO / "fits"
sys.path.insert(0, str(FITS))

import fits_report  # noqa: E402
import make_fits  # noqa: E402


def test_readme_is_generated_from_the_results():
    results = fits_report._floats(json.loads((FITS / "results.json").read_text()))
    old = FITS / fits_report.OLD_LAW_FILE
    previous = fits_report._floats(json.loads(old.read_text())) if old.is_file() else None
    assert (FITS / "README.md").read_text() == fits_report.readme(results, previous)
    # every soft-sphere row names a law the scene key allows (rows before the key: cundall_strack)
    assert set(fits_report.soft_laws(results)) <= {"impulse_ratio", "cundall_strack"}


def test_finished_runs_are_kept_and_same_scenes_copied(tmp_path, monkeypatch):
    import roughgas.simulate

    def refuse(*a, **k):
        raise AssertionError("a finished or duplicate scene was simulated")

    monkeypatch.setattr(roughgas.simulate, "run_batch", refuse)
    shutil.copytree(FITS / "runs" / "soft" / "paper-fig2-rtm0.4", tmp_path / "soft" / "paper-fig2-rtm0.4")
    names = ["paper-fig2-rtm0.4", "paper-fig3-rn0.95", "paper-fig3-mu0.5"]
    make_fits.simulate(["soft"], 11025, 2000, log=lambda m: None, runs=tmp_path, only=names)
    ref = (tmp_path / "soft" / names[0] / "temperatures.csv").read_text()
    for name in names[1:]:
        assert (tmp_path / "soft" / name / "temperatures.csv").read_text() == ref


@pytest.mark.parametrize("batch", [1, 4, 8])
def test_soft_batches_group_equal_N_and_close_contact_times(batch):
    from roughgas.simulate import default_contact_time

    todo = [(n, make_fits.scene_for(n, "soft", 11025, 2000)) for n in make_fits.paper_scenes()]
    groups = make_fits.soft_batches(todo, batch)
    assert sorted(n for g in groups for n, _ in g) == sorted(n for n, _ in todo)
    for g in groups:
        assert 1 <= len(g) <= batch
        assert len({s.particles.N for _, s in g}) == 1
        tn = [default_contact_time(s) for _, s in g]
        assert max(tn) <= 1.1 * min(tn) * (1 + 1e-12)  # the documented spread, up to round-off
