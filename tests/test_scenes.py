"""Tests of roughgas.scenes: TOML loading, validation naming the key, packaged scenes, and the
``roughgas scenes`` command."""

import math

import pytest

from roughgas import ParameterError
from roughgas.cli import main
from roughgas.scenes import MAX_AREA_FRACTION, list_scenes, load_scene, scene_from_toml

MINIMAL = """
[particles]
N = 64
area_fraction = 0.2
[collision]
normal_restitution = 0.9
max_tangential_restitution = 0.4
"""


def test_minimal_scene_gets_documented_defaults():
    s = scene_from_toml(MINIMAL)
    assert s.collision.friction == math.inf
    assert (s.particles.diameter, s.particles.mass, s.particles.inertia_factor) == (1.0, 1.0, 0.4)
    assert s.numerics.contact_time is None and s.numerics.steps_per_contact is None
    # L from phi = N pi a^2 / L^2 with a = 1/2.
    assert s.particles.box_length == pytest.approx(math.sqrt(64 * math.pi * 0.25 / 0.2), rel=1e-14)


@pytest.mark.parametrize("text", ['friction = "inf"', 'friction = "Infinity"', "friction = inf"])
def test_friction_accepts_inf(text):
    s = scene_from_toml(MINIMAL + text + "\n")
    assert s.collision.friction == math.inf


@pytest.mark.parametrize(
    "extra, named",
    [
        ("[collision]\nfrictoin = 0.5\n", "frictoin"),
        ("[numerics]\nstep_per_contact = 10\n", "step_per_contact"),
        ("[drive]\nxi0 = 1\n", "drive"),
    ],
)
def test_unknown_keys_are_named(extra, named):
    text = MINIMAL.replace("[collision]\n", "[collision]\n" + extra.split("\n", 1)[1]) if extra.startswith("[collision]") else MINIMAL + extra
    with pytest.raises(ParameterError, match=named):
        scene_from_toml(text)


@pytest.mark.parametrize(
    "key, value, named",
    [
        ("normal_restitution", "1.2", "normal_restitution"),
        ("max_tangential_restitution", "-1.5", "max_tangential_restitution"),
        ("friction", "-0.1", "friction"),
        ("friction", '"lots"', "friction"),
    ],
)
def test_out_of_range_collision_values_are_named(key, value, named):
    lines = [ln for ln in MINIMAL.splitlines() if not ln.startswith(key)]
    text = "\n".join(lines).replace("[collision]", f"[collision]\n{key} = {value}")
    with pytest.raises(ParameterError, match=named):
        scene_from_toml(text)


@pytest.mark.parametrize(
    "override, named",
    [
        ({"particles.N": 1}, "N"),
        ({"particles.N": 10.5}, "N"),
        ({"particles.area_fraction": MAX_AREA_FRACTION}, "area_fraction"),
        ({"particles.area_fraction": 0.0}, "area_fraction"),
        ({"driving.xi0": -1.0}, "xi0"),
        ({"protocol.duration": 0.0}, "duration"),
        ({"protocol.sample_interval": 100.0}, "sample_interval"),
        ({"numerics.steps_per_contact": 0.5}, "steps_per_contact"),
        ({"numerics.contact_time": -1.0}, "contact_time"),
        ({"numerics.dtype": "float16"}, "dtype"),
        ({"numerics.stepping": "adaptive"}, "stepping"),
        ({"protocol.seed": -1}, "seed"),
    ],
)
def test_out_of_range_values_name_the_key(override, named):
    with pytest.raises(ParameterError, match=named):
        scene_from_toml(MINIMAL).replace(**override)


@pytest.mark.parametrize("name", list_scenes())
def test_packaged_scene_loads_and_round_trips(name):
    scene = load_scene(name)
    assert scene_from_toml(scene.to_toml(), name=name) == scene


def test_packaged_paper_scenes_have_the_paper_parameters():
    names = list_scenes()
    assert {"demo", "dilute"} <= set(names)
    paper = [load_scene(n) for n in names if n.startswith("paper-")]
    # the paper's runs: phi = 0.34, N = 11025 (Cafiero & Luding, three figures)
    assert len({n.split("-")[1] for n in names if n.startswith("paper-")}) == 3
    assert all(s.particles.N == 11025 and s.particles.area_fraction == 0.34 for s in paper)


def test_round_trip_with_inf_and_numerics(tmp_path):
    s = scene_from_toml(MINIMAL + "[numerics]\ncontact_time = 0.01\nsteps_per_contact = 25\n")
    path = tmp_path / "mine.toml"
    path.write_text(s.to_toml())
    back = load_scene(path)
    assert back.to_dict() == s.to_dict() and back.name == "mine"
    assert back.numerics.contact_time == 0.01 and back.collision.friction == math.inf


def test_missing_scene_is_an_error():
    with pytest.raises(ParameterError, match="no scene named"):
        load_scene("no-such-scene")
    with pytest.raises(FileNotFoundError):
        load_scene("missing/file.toml")


def test_scenes_command_lists_and_prints(capsys):
    assert main(["scenes"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [ln.split()[0] for ln in lines] == list_scenes()
    assert "N=11025" in next(ln for ln in lines if ln.startswith("paper-fig1-rtm0.4 "))
    assert main(["scenes", "paper-fig3-mu0.5"]) == 0
    text = capsys.readouterr().out
    assert scene_from_toml(text, name="paper-fig3-mu0.5") == load_scene("paper-fig3-mu0.5")


def test_scenes_command_unknown_name_exits_2(capsys):
    assert main(["scenes", "nonexistent"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nonexistent" in err[0]


def test_unknown_names_suggest_the_closest():
    from roughgas import ParameterError

    with pytest.raises(ParameterError) as info:
        load_scene("dem")
    msg = str(info.value)
    assert "did you mean 'demo'" in msg and "paper-fig1" not in msg  # not all 24 names on one line
    scene = load_scene("demo")
    with pytest.raises(ParameterError, match="did you mean 'particles.N'"):
        scene.replace(N=500)
    with pytest.raises(ParameterError, match="'mu' means 'friction'"):
        scene.replace(**{"collision.mu": 0.3})
