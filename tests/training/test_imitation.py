"""Imitation (behaviour cloning) of an FSM agent: the teacher's actions beside what the student
sees, windows that never cross an episode, a loss that falls to the teacher's labels, and
``hpsp imitate`` writing a checkpoint that drives a slot and starts training."""

import dataclasses
import subprocess
import sys

import numpy as np
import pytest
import torch

from hpsp.agents.mdsl.policy import load_network
from hpsp.training.commands import UsageError
from hpsp.training.imitation import (
    Columns,
    Demonstrations,
    ImitationConfig,
    _observations,
    demonstrate,
    engaged_windows,
    evaluate_windows,
    fit,
    imitate,
    make_teacher_env,
    spaced_windows,
    student,
    window_memories,
    windows,
)


def hpsp(*args):
    return subprocess.run([sys.executable, "-m", "hpsp.training.cli", *args],
                          capture_output=True, text=True)  # fmt: skip


def fake(episodes: list[int]) -> Demonstrations:
    n = len(episodes)
    return Demonstrations(
        np.zeros((n, 2, 2, 3), np.uint8),
        np.zeros((n, 2, 4), np.float16),
        np.zeros((n, 1), np.float32),
        np.zeros((n, 7), np.int64),
        np.zeros(n, np.float32),
        np.zeros(n, bool),
        np.array(episodes),
        [],
    )


def test_windows_stay_inside_one_episode():
    data = fake([0, 0, 0, 1, 1, 1, 1, 2])
    assert windows(data, {0, 1, 2}, 3).tolist() == [0, 3, 4]
    assert windows(data, {1}, 2).tolist() == [3, 4, 5]
    assert windows(data, {2}, 2).tolist() == []


def test_spaced_windows_start_every_so_many_steps_into_their_episode():
    data = fake([0] * 7 + [1] * 5 + [2])
    firsts = windows(data, {0, 1, 2}, 2)
    assert firsts.tolist() == [0, 1, 2, 3, 4, 5, 7, 8, 9, 10]
    assert spaced_windows(data, firsts, 1).tolist() == firsts.tolist()
    assert spaced_windows(data, firsts, 3).tolist() == [0, 3, 7, 10]
    assert spaced_windows(data, windows(data, {1}, 2), 2).tolist() == [7, 9]


@pytest.mark.slow
def test_the_held_out_figures_read_the_spaced_windows(tmp_path):
    cfg = ImitationConfig(scenario="shooting-range", teacher="scripted", episodes=6,
                          time_limit_s=3.0, epochs=1, window_steps=4, batch_windows=4,
                          held_out_every=4)  # fmt: skip
    data = demonstrate(cfg, tmp_path / "demos")
    net = student(cfg)
    row = fit(net, data, cfg)[-1]
    every = windows(data, set(cfg.held_out()), cfg.window_steps)
    spaced = spaced_windows(data, every, 4)
    assert 0 < len(spaced) < len(every) / 3
    assert row["held_out_cross_entropy"] == pytest.approx(
        evaluate_windows(net, data, spaced, cfg)["cross_entropy"]
    )
    assert row["held_out_cross_entropy"] != evaluate_windows(net, data, every, cfg)["cross_entropy"]


def acted_memories(net, data, rows) -> torch.Tensor:
    """The memory acting holds before each of ``rows`` (consecutive), stepped one at a time
    from the first, cleared where the demonstrations say."""
    memory, out = net.initial_memory(1), []
    with torch.no_grad():
        for r in rows:
            if data.starts[r]:
                memory = torch.zeros_like(memory)
            out.append(memory[0])
            memory = net(_observations(data, np.array([r])), memory).memory
    return torch.stack(out)


@pytest.mark.slow
def test_a_windows_memory_is_empty_at_its_start_or_warmed_as_acting_had_it():
    from hpsp.agents.mdsl.network import MemoryDecisionNetwork, NetworkConfig

    torch.manual_seed(0)
    net = MemoryDecisionNetwork(NetworkConfig(memory_steps=3, memory_stride=2, n_features=1))
    rng = np.random.default_rng(0)
    n = 24  # episode 0: steps 0-13, a respawn at 9; episode 1: steps 14-23
    data = fake([0] * 14 + [1] * 10)
    data.rgb = rng.integers(0, 255, (n, 84, 84, 3), dtype=np.uint8)
    data.audio = rng.normal(size=(n, 2, 2520)).astype(np.float16)
    data.starts[[0, 9, 14]] = True
    firsts, length = np.array([0, 3, 8, 12, 16]), 4
    span = net.cfg.memory_span
    assert span == 6
    cold = window_memories(net, data, firsts, length).view(length, len(firsts), span, -1)
    warm = window_memories(net, data, firsts, length, burn=span)
    warm = warm.view(length, len(firsts), span, -1)
    for w, first in enumerate(firsts):
        window = range(first, first + length)
        # Cold: as an episode starting at the window's first step (and its clearings kept).
        starts = data.starts.copy()
        data.starts[first] = True
        torch.testing.assert_close(cold[:, w], acted_memories(net, data, window))
        data.starts = starts
        # Warm: as acting from the episode's first step had it.
        episode_start = 0 if first < 14 else 14
        acted = acted_memories(net, data, range(episode_start, first + length))
        torch.testing.assert_close(warm[:, w], acted[first - episode_start :])
    assert not torch.equal(cold, warm)
    assert warm[0, 1].abs().sum(-1).gt(0).tolist() == [0, 0, 0, 1, 1, 1], "steps 0-2 before 3"
    assert warm[1, 2].abs().sum(-1).eq(0).all(), "step 9 follows the respawn"
    one = window_memories(net, data, np.array([5]), 1)
    assert one.shape == (1, span, net.code_size) and not one.any()


def test_engaged_windows_are_those_with_a_step_where_the_teacher_saw_an_enemy():
    data = fake([0, 0, 0, 0, 0, 1, 1, 1])
    firsts = windows(data, {0, 1}, 2)
    assert engaged_windows(data, firsts, 2).tolist() == [], "no engaged column: none"
    data.engaged = np.array([0, 0, 1, 0, 0, 0, 0, 1], bool)
    assert firsts.tolist() == [0, 1, 2, 3, 5, 6]
    assert engaged_windows(data, firsts, 2).tolist() == [1, 2, 6]


def test_the_demonstrations_are_the_teachers_episodes_seen_as_the_student_sees_them(tmp_path):
    cfg = ImitationConfig(scenario="shooting-range", teacher="scripted", episodes=2,
                          time_limit_s=2.0)  # fmt: skip
    data = demonstrate(cfg, tmp_path / "demos")
    assert set(data.episode.tolist()) == {0, 1} and data.starts[0] and data.starts[len(data) // 2]
    assert data.rgb.shape[1:] == (84, 84, 3) and data.rgb.std() > 0, "first-person pixels"
    assert data.audio.shape[1] == 2 and data.actions.shape[1] == 7
    fired = data.actions[:, 6] == 1  # the weapon branch: the scripted hunter shoots on sight
    assert fired.any() and not fired.all()
    assert np.isfinite(data.returns).all()
    # On disk, not in memory: each column is mapped from its file, a row per step.
    for name in ("rgb", "audio", "features", "actions", "returns", "starts", "episode", "engaged"):
        column = getattr(data, name)
        assert isinstance(column, np.memmap) and len(column) == len(data), name
        assert (tmp_path / "demos" / f"{name}.raw").stat().st_size == column.nbytes


def test_a_rollout_plays_while_the_teacher_labels_every_state(tmp_path):
    """DAgger: the states are the rollout policy's, the labels the teacher's."""
    from hpsp.platform.env.features import FEATURE_NAMES

    magazine = FEATURE_NAMES.index("magazine")
    cfg = ImitationConfig(scenario="shooting-range", teacher="scripted", episodes=2,
                          time_limit_s=2.0)  # fmt: skip
    taught = demonstrate(cfg, tmp_path / "teacher")
    assert (np.diff(taught.features[:, magazine]) < 0).any(), "the teacher fires"
    idle = demonstrate(dataclasses.replace(cfg, rollout="idle"), tmp_path / "idle")
    assert (idle.actions[:, 6] == 1).any(), "asked, the teacher would fire"
    assert (idle.features[:, magazine] == idle.features[0, magazine]).all(), "the rollout did not"
    assert idle.kills == [0, 0]
    asked = demonstrate(dataclasses.replace(cfg, rollout="idle", rollout_share=0.0),
                        tmp_path / "none")  # fmt: skip
    np.testing.assert_array_equal(asked.actions, taught.actions)
    np.testing.assert_array_equal(asked.features, taught.features)
    both = demonstrate(dataclasses.replace(cfg, rollout="idle", rollout_from=1), tmp_path / "both")
    first = both.episode == 0  # the teacher's own episode, then the rollout's
    np.testing.assert_array_equal(both.actions[first], taught.actions[taught.episode == 0])
    second = both.features[~first, magazine]
    assert (second == second[0]).all() and both.kills[1] == 0
    with pytest.raises(ValueError, match="parameter 'rollout' must be a policy of"):
        ImitationConfig(rollout="nobody")
    with pytest.raises(ValueError, match="parameter 'rollout_share' must be"):
        ImitationConfig(rollout="idle", rollout_share=1.5)


def test_an_aggregate_holds_out_the_last_sixth_of_each_part():
    assert ImitationConfig(episodes=24).held_out() == [20, 21, 22, 23]
    assert ImitationConfig(episodes=24, rollout_from=12).held_out() == [20, 21, 22, 23], (
        "no rollout"
    )
    dagger = ImitationConfig(episodes=24, rollout="idle", rollout_from=12)
    assert dagger.held_out() == [10, 11, 22, 23], "the teacher's and the student's episodes tested"
    big = ImitationConfig(episodes=240, rollout="idle", rollout_from=200).held_out()
    assert big == [*range(167, 200), *range(234, 240)]
    assert ImitationConfig(episodes=3, rollout="idle", rollout_from=1).held_out() == [2]


def test_columns_refuse_a_row_of_another_shape(tmp_path):
    columns = Columns(tmp_path)
    columns.append("x", np.zeros(3, np.float32))
    columns.append("x", np.ones((2, 3), np.float32), many=True)
    with pytest.raises(ValueError, match=r"column 'x': a row of float32\(4,\)"):
        columns.append("x", np.zeros(4, np.float32))
    mapped = columns.map()["x"]
    assert mapped.shape == (3, 3) and mapped[1:].tolist() == [[1, 1, 1]] * 2


@pytest.mark.parametrize("warm", [False, True], ids=["cold", "warm"])
@pytest.mark.slow
def test_the_students_cross_entropy_falls_from_uniform_to_the_teachers_labels(tmp_path, warm):
    cfg = ImitationConfig(scenario="shooting-range", teacher="scripted", episodes=8,
                          time_limit_s=4.0, epochs=4, window_steps=4, batch_windows=8,
                          lr=1e-3, warm_memory=warm)  # fmt: skip
    summary = imitate(cfg, tmp_path / "run", progress=False)
    data = demonstrate(cfg, tmp_path / "demos")
    uniform = float(np.log([3, 3, 3, 3, 4, 2, 3]).sum())  # an untrained policy's, about
    frequencies = 0.0  # a student that knows only each branch's action frequencies
    for b in range(data.actions.shape[1]):
        p = np.bincount(data.actions[:, b]) / len(data)
        frequencies -= float(np.sum(p[p > 0] * np.log(p[p > 0])))
    # 242 steps are too few to generalise from pixels (the arena's imitation is measured in
    # docs/learning): here the loss falls from uniform to within reach of the labels'.
    assert summary["train_cross_entropy"] < frequencies + 0.2 * (uniform - frequencies)
    assert summary["held_out_agreement"] > 0.3
    payload = torch.load(tmp_path / "run" / "imitation.pt", weights_only=True)
    assert payload["imitation"]["teacher"] == "scripted"
    assert payload["imitation"]["warm_memory"] is warm
    for name in ("loss.csv", "loss.png", "loss.svg", "config.json"):
        assert (tmp_path / "run" / name).stat().st_size > 0
    assert sorted(p.name for p in (tmp_path / "run").iterdir()) == [
        "config.json",
        "imitation.pt",
        "loss.csv",
        "loss.png",
        "loss.svg",
    ], "the demonstrations' files are gone with the run's end"


@pytest.mark.slow
def test_the_building_is_imitated_with_its_route_hint_from_a_checkpoint_attacks_balanced(tmp_path):
    cfg = ImitationConfig(scenario="building-one-floor", teacher="fsm-clearer", episodes=2,
                          time_limit_s=3.0, epochs=1, window_steps=2, batch_windows=2,
                          balance=("weapon",))  # fmt: skip
    data = demonstrate(cfg, tmp_path / "demos")
    assert data.objective is not None and data.objective.shape == (len(data), 5)
    assert np.isfinite(data.objective).all() and data.objective.std() > 0, "the route hint"
    summary = imitate(cfg, tmp_path / "bc", progress=False)
    assert np.isfinite([summary[f"held_out_{b}"] for b in ("move", "turn", "weapon")]).all()
    weights = tmp_path / "bc" / "imitation.pt"
    assert load_network(str(weights)).cfg.use_objective
    started = student(ImitationConfig(**(vars(cfg) | {"init": str(weights)})))
    for k, v in load_network(str(weights)).state_dict().items():
        torch.testing.assert_close(started.state_dict()[k], v)
    with pytest.raises(ValueError, match=r"'balance' must be names from \[.*'fire'"):
        ImitationConfig(balance=("fire",))


@pytest.mark.slow
def test_the_other_slots_play_the_policies_given_and_unknown_ones_are_refused(tmp_path):
    cfg = ImitationConfig(scenario="shooting-range", teacher="scripted",
                          slots={"target": "idle"})  # fmt: skip
    env, _ = make_teacher_env(cfg)
    try:
        others = [s.policy for n, s in env.scenario.slot_specs() if n != "blue_0"]
    finally:
        env.close()
    assert others == ["idle"], "the scenario's own is 'strafe'"
    with pytest.raises(ValueError, match=r"parameter 'slots' must be a policy of .*'nobody'"):
        ImitationConfig(slots={"red": "nobody"})
    refusals = (("target=nobody", "--slot: ImitationConfig: parameter 'slots'"),
                ("red_9=idle", "--slot:"), ("target", "--slot must be SLOT=POLICY"))  # fmt: skip
    for slot, message in refusals:
        refused = hpsp("imitate", "shooting-range", "--slot", slot,
                       "--out", str(tmp_path / "no"))  # fmt: skip
        assert refused.returncode == 2 and message in refused.stderr, refused.stderr
        assert not (tmp_path / "no").exists()


@pytest.mark.slow
def test_an_aggregate_reports_the_rollouts_held_out_states_apart(tmp_path):
    cfg = ImitationConfig(scenario="shooting-range", teacher="scripted", episodes=12,
                          time_limit_s=3.0, epochs=1, window_steps=4, batch_windows=8,
                          rollout="idle", rollout_from=6)  # fmt: skip
    summary = imitate(cfg, tmp_path / "dagger", progress=False)
    own = summary["held_out_rollout_cross_entropy"]
    assert own > 0 and 0 <= summary["held_out_rollout_agreement"] <= 1
    assert own != summary["held_out_cross_entropy"], "episodes 4, 5 (the teacher's) and 10, 11"
    header = (tmp_path / "dagger" / "loss.csv").read_text().splitlines()[0].split(",")
    assert {"held_out_rollout_cross_entropy", "held_out_rollout_weapon"} <= set(header)
    plain = imitate(dataclasses.replace(cfg, rollout=""), tmp_path / "bc", progress=False)
    assert "held_out_rollout_cross_entropy" not in plain


@pytest.mark.slow
def test_engaged_share_draws_that_share_of_each_minibatch_from_the_teachers_fights(
    tmp_path, monkeypatch
):
    import hpsp.training.imitation as imitation

    cfg = ImitationConfig(scenario="arena-easy", teacher="fsm", episodes=6, time_limit_s=6.0,
                          epochs=1, window_steps=4, batch_windows=8)  # fmt: skip
    data = demonstrate(cfg, tmp_path / "demos")
    fired = data.actions[:, 6] == 1  # the FSM agent shoots at what it sees, and not always sees
    assert fired.any() and data.engaged[fired].all() and 0.05 < data.engaged.mean() < 0.5
    drawn, real = [], imitation.losses
    monkeypatch.setattr(imitation, "losses", lambda net, d, firsts, c: (
        drawn.append((c.engaged_share, firsts)) or real(net, d, firsts, c)))  # fmt: skip
    for share in (0.0, 0.5):
        rows = fit(student(cfg), data, dataclasses.replace(cfg, engaged_share=share))
        assert rows[-1]["train_engaged_windows"] > 0
        assert np.isfinite(rows[-1]["held_out_engaged_weapon"]), "the fights held out, apart"
    train = windows(data, set(range(5)), 4)
    fights = set(engaged_windows(data, train, 4).tolist())
    for share, least in ((0.0, 0), (0.5, 4)):
        batches = [f for s, f in drawn if s == share and len(f) == 8]  # not the held-out chunks
        counts = [sum(int(w) in fights for w in firsts) for firsts in batches]
        assert batches and min(counts) >= least, (share, counts)
    share_of_fights = len(fights) / len(train)
    assert share_of_fights < 0.5, "without the share, a batch is mostly not fighting"
    with pytest.raises(ValueError, match="'engaged_share'"):
        ImitationConfig(engaged_share=1.5)


@pytest.mark.slow
def test_prior_correction_gives_the_balanced_branch_back_the_teachers_base_rates(tmp_path):
    """Logit adjustment: the same run with and without it differs only in the weapon head's bias,
    by the log of the labels' shares; with sampled play the attack becomes as rare as the
    teacher's."""
    cfg = ImitationConfig(scenario="arena-easy", teacher="fsm", episodes=4, time_limit_s=6.0,
                          epochs=1, window_steps=4, batch_windows=8,
                          balance=("weapon",))  # fmt: skip
    plain = imitate(cfg, tmp_path / "plain", progress=False)
    corrected = imitate(dataclasses.replace(cfg, prior_correction=1.0), tmp_path / "corrected",
                        progress=False)  # fmt: skip
    assert "label_share_weapon_attack" not in plain
    share = np.array([corrected[f"label_share_weapon_{v}"] for v in ("none", "attack", "reload")])
    assert share.sum() == pytest.approx(1) and 0 < share[1] < 0.2 and share[2] == 0
    before = load_network(str(tmp_path / "plain" / "imitation.pt")).state_dict()
    after = load_network(str(tmp_path / "corrected" / "imitation.pt")).state_dict()
    changed = [k for k in before if not torch.equal(before[k], after[k])]
    assert changed == ["policy.6.bias"], changed
    shift = (after["policy.6.bias"] - before["policy.6.bias"]).numpy()
    np.testing.assert_allclose(shift, [0, np.log(share[1] / share[0]), 0], atol=2e-3)
    with pytest.raises(ValueError, match="'prior_correction' corrects the balanced branches"):
        ImitationConfig(prior_correction=1.0)


@pytest.mark.slow
def test_hpsp_imitate_writes_a_policy_that_plays_and_a_start_for_training(tmp_path):
    out = tmp_path / "bc"
    made = hpsp("imitate", "shooting-range", "--teacher", "scripted",
                "--episodes", "2", "--time-limit-s", "2", "--epochs", "1", "--out", str(out),
                "--no-progress")  # fmt: skip
    assert made.returncode == 0, made.stderr
    assert "held-out episodes: cross-entropy" in made.stdout
    short = hpsp("imitate", "shooting-range", "--teacher", "scripted",
                 "--episodes", "2", "--time-limit-s", "0.3", "--out", str(tmp_path / "short"),
                 "--no-progress")  # fmt: skip
    assert short.returncode == 2 and "--window-steps: the teacher's episodes" in short.stderr
    played = hpsp("run", "shooting-range", "--episodes", "1", "--slot",
                  f"blue_0=ckpt:{out}/imitation.pt", "--out", str(tmp_path / "eval"),
                  "--no-progress", "--quiet")  # fmt: skip
    assert played.returncode == 0, played.stderr
    trained = hpsp("train", "shooting-range", "--workers", "1", "--frames", "200",
                   "--no-progress", "--eval-episodes", "0", "--actions", "branches",
                   "--init", str(out / "imitation.pt"),
                   "--out", str(tmp_path / "train"))  # fmt: skip
    assert trained.returncode == 0, trained.stderr
    for bad, option in ((("--episodes", "1"), "--episodes"), (("--balance", "fire"), "--balance"),
                        (("--init", str(tmp_path / "none.pt")), "--init"),
                        (("--engaged-share", "2"), "--engaged-share"),
                        (("--prior-correction", "1"), "--prior-correction"),
                        (("--memory-stride", "0"), "--memory-stride")):  # fmt: skip
        refused = hpsp("imitate", *bad, "--out", str(tmp_path / "no"))
        assert refused.returncode == 2 and f"{option}:" in refused.stderr, refused.stderr
        assert not (tmp_path / "no").exists()


def test_hpsp_imitate_takes_the_memorys_stride_and_warming():
    from hpsp.training.cli import build_parser
    from hpsp.training.commands import imitate as command

    parser = build_parser()
    plain = command.config_from_args(parser.parse_args(["imitate", "--out", "o"]))
    assert (plain.memory_stride, plain.warm_memory) == (1, False)
    args = parser.parse_args(["imitate", "--memory-stride", "4", "--warm-memory", "--out", "o"])
    cfg = command.config_from_args(args)
    assert (cfg.memory_stride, cfg.warm_memory) == (4, True)
    assert student(cfg).cfg.memory_span == 20
    assert plain.held_out_every == 1
    spaced = parser.parse_args(["imitate", "--held-out-every", "8", "--out", "o"])
    assert command.config_from_args(spaced).held_out_every == 8
    with pytest.raises(UsageError, match="--held-out-every"):
        command.config_from_args(parser.parse_args(["imitate", "--held-out-every", "0",
                                                    "--out", "o"]))  # fmt: skip
