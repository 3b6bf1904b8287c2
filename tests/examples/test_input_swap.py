"""examples/input_swap.py: which input makes a learned policy act differently in a second
scenario, told by swapping each input in from the first."""

from __future__ import annotations

from pathlib import Path

MODEL = Path(__file__).resolve().parents[2] / "models" / "clearer-floor.pt"


def test_the_input_that_differs_is_the_one_whose_swap_brings_the_policy_back(
    load_example, tmp_path, capsys
):
    example = load_example("input_swap")
    net = example.load_network(MODEL)
    first = example.first_observation("building-floor", 810001)
    # The same view with one input changed: a time limit of 300 s instead of 150 s.
    second = first | {"features": first["features"].copy()}
    second["features"][-1] = 300.0
    rows = dict(example.swaps(net, first, second))
    assert list(rows) == ["first", "second"] + [f"second, first's {k}" for k in example.INPUTS]

    def distance(label):
        return example.distance(rows[label], rows["first"])

    assert distance("second, first's features") < 1e-6 < distance("second")
    assert distance("second, first's rgb") == distance("second")
    png = tmp_path / "views.png"
    assert example.main([str(MODEL), "building-floor", "building-one-floor", "--save",
                         str(png)]) == 0  # fmt: skip
    out = capsys.readouterr().out
    assert "second, first's rgb" in out and "distance" in out and png.stat().st_size > 0
