"""Initiation classifiers: Equation-1 weights, class balance, the weighted loss, fitting, saving."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
import torch
from gymnasium import spaces

from sb3_initsets.learners.classifiers import (
    InitiationClassifier,
    class_balance,
    equation1_weights,
    weighted_bce,
)

BOX = spaces.Box(-1, 1, (1,), np.float32)


def test_equation1_weights():
    v = np.array([0.9, 0.2, 1.3, -0.1])
    y = np.array([1, 0, 0, 1])
    np.testing.assert_allclose(equation1_weights(v, y, "both"), [0.9, 0.8, 0.0, 0.0])
    np.testing.assert_allclose(equation1_weights(v, y, "negatives"), [1.0, 0.8, 0.0, 1.0])
    np.testing.assert_allclose(equation1_weights(v, y, "none"), [1, 1, 1, 1])
    np.testing.assert_allclose(equation1_weights(v, y), [1.0, 0.8, 0.0, 1.0])  # the default
    with pytest.raises(
        ValueError,
        match=re.escape("reweight must be one of ['none', 'negatives', 'both'], got 'pos'"),
    ):
        equation1_weights(v, y, "pos")


def test_minority_class_is_boosted_by_the_class_ratio():
    assert class_balance(np.array([1, 0, 0, 0])).tolist() == [3.0, 1.0, 1.0, 1.0]
    assert class_balance(np.array([1, 1, 1, 0, 0])).tolist() == [1.0, 1.0, 1.0, 1.5, 1.5]
    assert class_balance(np.array([1, 1])).tolist() == [1.0, 1.0]
    # two minority positives: 6 / 2 (a product n_neg * n_pos would give 12)
    assert class_balance(np.array([1, 0, 1, 0, 0, 0, 0, 0])).tolist() == [3.0, 1.0] * 2 + [1.0] * 4


def test_weighted_loss_equals_hand_computed_value():
    logits = torch.tensor([0.0, 2.0, -1.0])
    labels = torch.tensor([1.0, 0.0, 0.0])
    w = torch.tensor([0.5, 2.0, 1.0])
    sig = lambda x: 1 / (1 + math.exp(-x))  # noqa: E731
    hand = (
        0.5 * -math.log(sig(0.0)) + 2.0 * -math.log(1 - sig(2.0)) + 1.0 * -math.log(1 - sig(-1.0))
    ) / 3
    assert weighted_bce(logits, labels, w).item() == pytest.approx(hand, rel=1e-6)


@pytest.mark.parametrize("reweight", ["negatives", "both"])
def test_example_weights_combine_equation1_and_balance(reweight):
    clf = InitiationClassifier(BOX, BOX, reweight=reweight)
    clf.add(np.array([[0.1]], np.float32), np.array([[0.5]]), True)
    clf.add(np.array([[0.2], [0.3], [0.4]], np.float32), np.zeros((3, 1)), False)
    values = {0.1: 0.8, 0.2: 0.1, 0.3: 0.6, 0.4: 1.2}
    asked = []  # the goals V(s, g) is asked at

    def vf(o, g):
        asked.append(np.array(g))
        return np.array([values[round(float(x), 1)] for x in o[:, 0]])

    _, labels, w = clf.example_weights(vf)
    # a boolean mask (1.0 == True would pass the list check), each example at its own goal
    assert labels.dtype == bool and labels.tolist() == [True, False, False, False]
    np.testing.assert_array_equal(asked[0], [[0.5], [0.0], [0.0], [0.0]])
    assert w.dtype == np.float32  # the network's dtype
    pos = 0.8 if reweight == "both" else 1.0
    np.testing.assert_allclose(w, [pos * 3.0, 0.9, 0.4, 0.0], rtol=1e-6)
    with pytest.raises(
        ValueError, match=re.escape(f"a weighted classifier (reweight={reweight!r}) needs value_fn")
    ):
        clf.fit()


def test_example_weights_of_dict_states_and_of_a_binary_classifier():
    # mutation survivors: the value function must get the Dict states themselves, and a binary
    # classifier needs no value function (its weights are the class balance alone)
    space = spaces.Dict({"observation": BOX, "achieved_goal": BOX})
    clf = InitiationClassifier(space, BOX, reweight="negatives")
    obs = {"observation": np.array([[0.1], [0.2]], np.float32), "achieved_goal": -np.ones((2, 1))}
    clf.add(obs, np.zeros((2, 1)), np.array([True, False]))
    vf = lambda o, g: 1.5 + o["observation"][:, 0] + o["achieved_goal"][:, 0]  # noqa: E731
    # V = 0.6 and 0.7: the positive keeps weight 1, the negative gets 1 - 0.7
    np.testing.assert_allclose(clf.example_weights(vf)[2], [1.0, 1.0 - 0.7], rtol=1e-6)
    binary = InitiationClassifier(BOX, BOX)
    binary.add(np.array([[0.1], [0.2], [0.3], [0.4]], np.float32), np.zeros((4, 1)), [1, 0, 0, 0])
    _, labels, w = binary.example_weights(None)
    assert labels.tolist() == [True, False, False, False] and w.tolist() == [3.0, 1.0, 1.0, 1.0]
    unbalanced = InitiationClassifier(BOX, BOX, balance=False)
    unbalanced.add(np.array([[0.1], [0.2], [0.3]], np.float32), np.zeros((3, 1)), [1, 0, 0])
    assert unbalanced.example_weights(None)[2].tolist() == [1.0, 1.0, 1.0]  # one per example


def test_binary_classifier_learns_a_threshold_and_predicts_before_fitting():
    clf = InitiationClassifier(BOX, BOX, seed=0, learning_rate=1e-2)
    x = np.linspace(-1, 1, 101, dtype=np.float32)[:, None]
    assert clf.fit() == {} and clf.predict_proba(x[:2]).tolist() == [1.0, 1.0]
    clf.add(x[:10], np.zeros(1), False)
    assert clf.predict_proba(x[:1]).tolist() == [0.0]  # only negatives so far
    clf.add(x, np.zeros(1), x[:, 0] > 0.2)
    for _ in range(10):
        stats = clf.fit()
    assert stats["accuracy"] > 0.95 and stats["n_positive"] == 40
    assert clf.predict(np.array([[-0.6], [0.7]], np.float32)).tolist() == [False, True]


def test_weighted_classifier_ignores_negatives_the_ivf_trusts():
    # negatives the IVF is sure about (V = 1) weigh 0: the classifier follows the positives
    clf = InitiationClassifier(BOX, BOX, reweight="negatives", seed=0, learning_rate=1e-2)
    x = np.linspace(-1, 1, 100, dtype=np.float32)[:, None]
    clf.add(x[50:], np.zeros(1), True)
    clf.add(x[50:], np.zeros(1), False)  # contradictory flukes, V says they succeed
    clf.add(x[:50], np.zeros(1), False)
    vf = lambda o, g: (o[:, 0] > 0).astype(np.float64)  # noqa: E731
    for _ in range(10):
        clf.fit(vf)
    assert clf.predict(np.array([[-0.5], [0.5]], np.float32)).tolist() == [False, True]


def test_rollouts_label_every_state_and_buffers_are_bounded():
    clf = InitiationClassifier(BOX, BOX, max_examples=5)
    clf.add_rollout(np.arange(8, dtype=np.float32)[:, None] / 10, np.zeros(1), True)
    clf.add_rollout(np.zeros((3, 1), np.float32), np.zeros(1), False)
    assert (clf.n_positive, clf.n_negative) == (5, 3)
    kept = sorted(clf.positives.get()[0]["_"][:, 0].astype(np.float64).round(1).tolist())
    assert kept == [0.3, 0.4, 0.5, 0.6, 0.7]  # the most recent five


def test_save_load_round_trip(tmp_path):
    clf = InitiationClassifier(BOX, BOX, seed=0)
    x = np.linspace(-1, 1, 50, dtype=np.float32)[:, None]
    clf.add(x, np.zeros(1), x[:, 0] > 0)
    clf.fit()
    clf.save(tmp_path / "c.pt")
    other = InitiationClassifier.load(tmp_path / "c.pt")
    np.testing.assert_array_equal(clf.predict_proba(x), other.predict_proba(x))
    assert (other.n_positive, other.n_negative, other.n_fits) == (25, 25, 1)


def test_bad_inputs():
    clf = InitiationClassifier(BOX, BOX)
    with pytest.raises(
        ValueError, match=re.escape("goals has shape (3, 2), expected (3, 1) or (1,)")
    ):
        clf.add(np.zeros((3, 1), np.float32), np.zeros((3, 2)), True)
    with pytest.raises(ValueError, match=re.escape("obs has shape (3, 2), expected (N, 1)")):
        clf.predict(np.zeros((3, 2)))
    with pytest.raises(
        TypeError, match=re.escape("InitiationClassifier goal_space must be a 1-D gymnasium Box")
    ):
        InitiationClassifier(BOX, spaces.Discrete(2))


def test_positives_access_sampling_inside_the_region_and_refit_from_scratch():
    clf = InitiationClassifier(spaces.Box(-1, 1, (1,)), spaces.Box(-1, 1, (1,)), seed=0)
    x = np.linspace(-1, 1, 200, dtype=np.float32)[:, None]
    clf.add(x, np.zeros((200, 1)), x[:, 0] > 0)
    pos, goals = clf.positive_examples()
    assert pos.shape == (100, 1) and (pos > 0).all() and goals.shape == (100, 1)
    neg, _ = clf.negative_examples()
    assert (neg <= 0).all() and len(neg) == 100
    for _ in range(20):
        clf.fit()
    inside, _ = clf.positives_inside(0.75)
    p = clf.predict_proba(pos)
    assert len(inside) == int((p > 0.75).sum()) and 0 < len(inside) <= 100
    assert (clf.predict_proba(inside) > 0.75).all()
    draws, _ = clf.sample_positives(500, np.random.default_rng(0))
    assert draws.shape == (500, 1) and np.isin(draws, inside).all()
    before = clf.predict_proba(x).copy()
    clf.fit(from_scratch=True)  # one short fit from fresh weights forgets the 20 above
    assert not np.allclose(clf.predict_proba(x), before, atol=0.05)
    clf.reset_parameters()
    assert not clf.trained and np.allclose(clf.predict_proba(x), 0.5)  # 100/200 positives
    with pytest.raises(ValueError, match=re.escape("threshold must be in [0, 1], got 2")):
        clf.positives_inside(2)
    empty = InitiationClassifier(spaces.Box(-1, 1, (1,)), spaces.Box(-1, 1, (1,)), seed=0)
    with pytest.raises(ValueError, match=re.escape("no positive example has P(s in I_o) > 0.75")):
        empty.sample_positives(1, np.random.default_rng(0))


# -- found by mutation testing (docs/testing.md) --------------------------------------------
DICT = spaces.Dict(
    {"pos": spaces.Box(-1, 1, (2,), np.float32), "img": spaces.Box(0, 255, (2, 3), np.uint8)}
)


def _dict_obs(n: int, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {
        "pos": rng.uniform(-1, 1, (n, 2)).astype(np.float32),
        "img": rng.integers(0, 255, (n, 2, 3)).astype(np.uint8),
    }


def _line(n: int = 50) -> tuple[np.ndarray, np.ndarray]:
    x = np.linspace(-1, 1, n, dtype=np.float32)[:, None]
    return x, x[:, 0] > 0


def test_constructor_checks_name_the_argument_and_quote_the_value():
    with pytest.raises(
        ValueError,
        match=re.escape("reweight must be one of ['none', 'negatives', 'both'], got 'all'"),
    ):
        InitiationClassifier(BOX, BOX, reweight="all")
    with pytest.raises(TypeError, match="goal_space must be a 1-D gymnasium Box"):
        InitiationClassifier(BOX, spaces.Box(-1, 1, (2, 2)))
    for name in ("epochs", "batch_size", "max_examples"):
        for bad in (0, True, 2.5, "3"):
            with pytest.raises(
                ValueError, match=re.escape(f"{name} must be a positive int, got {bad!r}")
            ):
                InitiationClassifier(BOX, BOX, **{name: bad})
    one = InitiationClassifier(BOX, BOX, epochs=1, batch_size=1, max_examples=1)
    assert (one.epochs, one.batch_size, one.positives.capacity) == (1, 1, 1)


def test_defaults_are_the_appendix_settings():
    # appendix B.3: 3 epochs of minibatches of 128 per refit; Adam 1e-3 as the reference code
    clf = InitiationClassifier(BOX, BOX)
    assert (clf.epochs, clf.batch_size) == (3, 128)
    assert clf.positives.capacity == clf.negatives.capacity == 10_000
    assert clf.optimizer.param_groups[0]["lr"] == 1e-3
    assert (clf.reweight, clf.balance) == ("none", True)


def test_learning_rate_and_net_arch_reach_the_network_and_survive_a_reset():
    clf = InitiationClassifier(BOX, BOX, learning_rate=0.05, net_arch=(7, 5), seed=0)
    shapes = [tuple(p.shape) for p in clf.net.parameters()]
    assert (7,) in shapes and (5, 7) in shapes and (128,) not in shapes
    clf.reset_parameters()
    assert [tuple(p.shape) for p in clf.net.parameters()] == shapes
    assert clf.optimizer.param_groups[0]["lr"] == 0.05


def test_a_seeded_fit_is_reproducible_minibatch_order_included():
    x, y = _line(300)
    preds = []
    for _ in range(2):
        clf = InitiationClassifier(BOX, BOX, seed=3, batch_size=16)
        clf.add(x, np.zeros(1), y)
        clf.fit()
        preds.append(clf.predict_proba(x))
    np.testing.assert_array_equal(preds[0], preds[1])
    other = InitiationClassifier(BOX, BOX, seed=3, batch_size=16)
    other.add(x, np.zeros(1), y)
    other.rng = np.random.default_rng(4)  # same initial weights, another minibatch order
    other.fit()
    assert not np.array_equal(other.predict_proba(x), preds[0])


def test_fit_takes_ceil_n_over_batch_size_steps_per_epoch_and_reports_its_numbers():
    x, y = _line(50)
    clf = InitiationClassifier(BOX, BOX, seed=0, epochs=2, batch_size=16)
    clf.add(x, np.zeros(1), y)
    out = clf.fit()
    steps = {int(s["step"]) for s in clf.optimizer.state.values()}
    assert steps == {2 * math.ceil(50 / 16)}
    assert set(out) == {"loss", "accuracy", "n_positive", "n_negative"}
    assert (out["n_positive"], out["n_negative"]) == (25.0, 25.0)
    assert out["accuracy"] == pytest.approx(float((clf.predict(x) == y).mean()))
    clf.fit()
    clf.fit()
    assert clf.n_fits == 3


def test_one_full_batch_reports_the_loss_over_every_example():
    # batch_size >= n: one minibatch per epoch holding all n examples, its loss taken before
    # the step: the loss of the untouched network on all examples, weights and balance included
    x = np.linspace(-1, 1, 9, dtype=np.float32)[:, None]
    y = x[:, 0] > 0.5  # 2 positives, 7 negatives: balance weights 3.5 on positives
    clf = InitiationClassifier(BOX, BOX, seed=0, epochs=1, batch_size=64)
    clf.add(x, np.zeros(1), y)
    with torch.no_grad():
        logits = clf.net({"_": torch.as_tensor(x)}).squeeze(1)
    w = torch.as_tensor(class_balance(y), dtype=torch.float32)
    expected = weighted_bce(logits, torch.as_tensor(y), w).item()
    assert clf.fit()["loss"] == pytest.approx(expected, rel=1e-6)


def test_fitting_needs_both_classes_and_one_example_of_each_is_enough():
    only_pos = InitiationClassifier(BOX, BOX)
    only_pos.add(np.zeros((3, 1), np.float32), np.zeros(1), True)
    only_neg = InitiationClassifier(BOX, BOX)
    only_neg.add(np.zeros((3, 1), np.float32), np.zeros(1), False)
    for clf in (only_pos, only_neg, InitiationClassifier(BOX, BOX)):
        assert not clf.can_fit() and clf.fit() == {} and not clf.trained
    both = InitiationClassifier(BOX, BOX)
    both.add(np.array([[0.5], [-0.5]], np.float32), np.zeros(1), np.array([True, False]))
    assert both.can_fit() and both.fit() != {} and both.trained


def test_weighted_fit_without_a_value_function_says_how_to_give_one():
    clf = InitiationClassifier(BOX, BOX, reweight="negatives")
    clf.add(np.array([[0.5], [-0.5]], np.float32), np.zeros(1), np.array([True, False]))
    with pytest.raises(ValueError, match=re.escape("fit(value_fn=ivf.value) (paper Eq. 1")):
        clf.fit()


def test_predictions_on_the_threshold_are_outside():
    # before a fit P = n_positive / n: 1 of 2 gives exactly 0.5, 3 of 4 exactly 0.75
    half = InitiationClassifier(BOX, BOX)
    half.add(np.array([[0.1], [0.2]], np.float32), np.zeros(1), np.array([True, False]))
    assert half.predict(np.zeros((2, 1), np.float32)).tolist() == [False, False]
    three = InitiationClassifier(BOX, BOX)
    three.add(np.zeros((4, 1), np.float32), np.zeros(1), np.array([True, True, True, False]))
    assert len(three.positives_inside()[1]) == 0  # default threshold 0.75, P == 0.75
    assert len(three.positives_inside(0.7)[1]) == 3
    assert len(three.positives_inside(0.0)[1]) == 3 and len(three.positives_inside(1.0)[1]) == 0


def test_a_single_positive_outside_the_region_is_not_returned():
    clf = InitiationClassifier(BOX, BOX)  # 1 positive of 4: P = 0.25 everywhere before a fit
    clf.add(np.array([[0.1], [0.2], [0.3], [0.4]], np.float32), np.zeros(1), [1, 0, 0, 0])
    obs, goals = clf.positives_inside(0.5)
    assert obs.shape == (0, 1) and goals.shape == (0, 1)
    assert len(clf.positives_inside(0.2)[1]) == 1


def test_dict_states_keep_their_keys_dtypes_and_checks():
    clf = InitiationClassifier(DICT, BOX, seed=0)
    obs = _dict_obs(6)
    labels = np.array([1, 1, 1, 0, 0, 0], bool)
    clf.add(obs, np.arange(6, dtype=np.float64)[:, None], labels)
    for (o, g), rows in (
        (clf.positive_examples(), slice(0, 3)),
        (clf.negative_examples(), slice(3, 6)),
    ):
        assert set(o) == {"pos", "img"} and o["img"].dtype == np.uint8
        np.testing.assert_array_equal(o["img"], obs["img"][rows])
        np.testing.assert_array_equal(o["pos"], obs["pos"][rows])
        assert g.dtype == np.float32 and g[:, 0].tolist() == list(range(6))[rows]
    clf.fit()
    inside, g = clf.positives_inside(0.0)
    assert set(inside) == {"pos", "img"} and len(g) == len(inside["pos"]) == 3
    with pytest.raises(
        ValueError, match=re.escape("obs['img'] has shape (6, 3, 2), expected (N, 2, 3)")
    ):
        clf.predict({"pos": obs["pos"], "img": obs["img"].transpose(0, 2, 1)})
    with pytest.raises(ValueError, match=re.escape("obs['pos'] has shape (6, 2), expected (N, 2)")):
        clf.predict({"pos": obs["pos"], "img": obs["img"][:5]})  # rows disagree between keys


def test_one_goal_is_broadcast_over_the_states_of_a_rollout():
    space = spaces.Box(-1, 1, (2,), np.float32)
    clf = InitiationClassifier(space, BOX)
    clf.add_rollout(np.zeros((3, 2), np.float32), np.array([0.25]), True)
    clf.add(np.zeros((2, 2), np.float32), np.array([-0.5]), False)
    assert clf.positive_examples()[1].tolist() == [[0.25]] * 3
    assert clf.negative_examples()[1].tolist() == [[-0.5]] * 2


def test_the_ring_buffer_keeps_the_most_recent_across_wrap_arounds():
    clf = InitiationClassifier(BOX, BOX, max_examples=5)
    for start, n in ((0, 3), (3, 4), (7, 2)):
        clf.add(np.arange(start, start + n, dtype=np.float32)[:, None], np.zeros(1), True)
    assert sorted(clf.positive_examples()[0][:, 0].tolist()) == [4, 5, 6, 7, 8]


def test_a_round_trip_keeps_non_default_settings_examples_and_refits_identically(tmp_path):
    clf = InitiationClassifier(
        DICT,
        BOX,
        reweight="both",
        balance=False,
        epochs=2,
        batch_size=4,
        max_examples=7,
        learning_rate=0.01,
        net_arch=(6,),
        seed=5,
    )
    obs = _dict_obs(9)
    clf.add(obs, np.linspace(0, 1, 9)[:, None], np.arange(9) % 3 == 0)
    value_fn = lambda o, g: g[:, 0]  # noqa: E731
    clf.fit(value_fn)
    clf.save(tmp_path / "c.initsets")
    back = InitiationClassifier.load(tmp_path / "c.initsets")
    for attr in ("reweight", "balance", "epochs", "batch_size", "goal_dim"):
        assert getattr(back, attr) == getattr(clf, attr), attr
    assert back._kwargs == clf._kwargs and back.positives.capacity == 7
    assert back.optimizer.param_groups[0]["lr"] == 0.01
    for a, b in (
        (clf.positive_examples(), back.positive_examples()),
        (clf.negative_examples(), back.negative_examples()),
    ):
        for k in ("pos", "img"):
            np.testing.assert_array_equal(a[0][k], b[0][k])
        np.testing.assert_array_equal(a[1], b[1])
    np.testing.assert_array_equal(
        clf.example_weights(value_fn)[2], back.example_weights(value_fn)[2]
    )
    assert clf.fit(value_fn) == back.fit(value_fn)  # same rng, weights and optimizer state
    np.testing.assert_array_equal(clf.predict_proba(obs), back.predict_proba(obs))
    again = InitiationClassifier.from_state_dict(clf.state_dict())  # the default device
    np.testing.assert_array_equal(again.predict_proba(obs), clf.predict_proba(obs))
    balanced = InitiationClassifier.from_state_dict(InitiationClassifier(BOX, BOX).state_dict())
    assert balanced.balance is True and balanced.reweight == "none"  # the defaults, kept too


def test_loading_refuses_what_is_not_a_classifier(tmp_path):
    from sb3_initsets.common.serialization import save

    for bad in ({"format": "sb3_initsets.IVF/1"}, [1, 2], None):
        with pytest.raises(ValueError, match=re.escape("not an InitiationClassifier state")):
            InitiationClassifier.from_state_dict(bad)
    save(tmp_path / "other.initsets", {"a": 1}, kind="sb3_initsets.IVF")
    with pytest.raises(ValueError, match="InitiationClassifier"):
        InitiationClassifier.load(tmp_path / "other.initsets")
