"""models/ publishes only what the code loads: every entry of models/index.toml names a file
here that plays in its scenario as a ckpt policy (and by name, model:NAME), and says how it was
trained and what it scores, its probe included."""

import tomllib
from pathlib import Path

import numpy as np
import pytest

from hpsp.agents.mdsl.policy import load_network
from hpsp.platform.env.scenario import load_scenario

MODELS = Path(__file__).resolve().parents[1] / "models"
INDEX = tomllib.loads((MODELS / "index.toml").read_text())
FIELDS = {"file", "scenario", "command", "frames", "probe", "seeds", "kills_sampled",
          "uses_image"}  # fmt: skip
PROBED = {
    "kills_image_held_sampled"
}  # an entry whose probe is still to be run says uses_image = "unknown"


def test_every_file_is_in_the_index_and_the_readme():
    listed = {entry["file"] for entry in INDEX.values()}
    assert listed == {p.name for p in MODELS.glob("*.pt")}
    readme = (MODELS / "README.md").read_text()
    assert all(f"`{name}`" in readme for name in listed)


@pytest.mark.parametrize("name", sorted(INDEX))
def test_a_published_model_loads_and_plays_in_its_scenario(name):
    entry = INDEX[name]
    assert set(entry) >= FIELDS, FIELDS - set(entry)
    path = MODELS / entry["file"]
    load_network(path)  # a refused format would raise, naming the file
    scenario = load_scenario(entry["scenario"])
    if scenario.world == "vizdoom":
        pytest.importorskip("vizdoom")
    from hpsp.platform.env.backend import make_backend

    backend = make_backend(load_scenario(entry["scenario"], policies={"blue_0": f"ckpt:{path}"}))
    try:
        backend.reset(900_000, episode=0)
        for _ in range(3):
            if backend.done:  # it may kill within three steps
                break
            backend.step({})
    finally:
        backend.close()
    # What the index says the model uses is what its probe measured: kills at least halved
    # with the image held (sampled, as every model is evaluated; greedy too where given).
    assert (entry["uses_image"] == "unknown") == (not set(entry) >= PROBED), name
    for mode in ("sampled", "greedy"):
        if f"kills_image_held_{mode}" in entry:
            kills, held = entry[f"kills_{mode}"], entry[f"kills_image_held_{mode}"]
            assert entry["uses_image"] == (kills > 0 and held <= kills / 2), (name, mode)
    assert np.isfinite(entry["frames"])


def test_a_published_model_plays_by_name_and_an_unknown_name_is_refused_listing_them():
    from hpsp.agents.mdsl.models import model_path
    from hpsp.platform.env.backend import make_backend
    from hpsp.training.evaluation import play_episode

    assert model_path("basic") == MODELS / INDEX["basic"]["file"]
    s = load_scenario("basic", policies={"blue_0": "model:basic?sample"})
    backend = make_backend(s)
    try:
        episode = play_episode(backend, 0, 900_000)
    finally:
        backend.close()
    assert episode.slots["blue_0"]["policy"] == "model:basic?sample"
    assert episode.slots["blue_0"]["kills"] == 1  # it aims (1.000 on the index's seeds)
    with pytest.raises(
        ValueError, match=r"no published model 'nobody' in .*published: \[.*'basic'"
    ):
        make_backend(load_scenario("basic", policies={"blue_0": "model:nobody"}))
