"""Instance AP, ScanNet's protocol and COCO-style: hand-computed cases and the prediction loaders.

Hand computation of ScanNet's AP (``_scannet_average_precision``): sort the
entries by ascending score; at each unique score s, TP = true entries scoring
>= s, FP = the other entries scoring >= s, FN = true entries below s + GT never
matched.  Append (precision 1, recall 0).  With r the recall list,
r' = [r0] + r + [0] and step_i = (r'_i - r'_{i+2}) / 2; AP = sum p_i * step_i.

The ScanNet patterns the cases below use, two GT instances unless said:
* both matched (scores 0.8, 0.9): p = [1, 1, 1], r = [1, .5, 0],
  steps [.25, .5, .25] -> AP 1.
* only the higher-scored one matched (TP 0.9, FP 0.8, one GT missed):
  p = [.5, 1, 1], r = [.5, .5, 0], steps [0, .25, .25] -> AP 0.5.
* only the lower-scored one matched (TP 0.8, FP 0.9, one GT missed):
  p = [.5, 0, 1], r = [.5, 0, 0], steps [.25, .25, 0] -> AP 0.125.
* one TP, the other GT missed, nothing else: p = [1, 1], r = [.5, 0],
  steps [.25, .25] -> AP 0.5.
* one GT, TP 0.9 and FP below it: p = [.5, 1, 1], r = [1, 1, 0],
  steps [0, .5, .5] -> AP 1 (a false positive below every TP costs nothing).
* one GT, TP and FP at the same score: one PR point p = .5, r = 1, then (1, 0):
  r' = [1, 1, 0, 0], steps [.5, .5] -> AP .5 * .5 + 1 * .5 = 0.75.

Hand computation of COCO's AP (``_interpolated_precision``): predictions not
ignored, by descending score; running recall = TP / GT and precision =
TP / (TP + FP); precision made non-increasing from the right; AP = the mean over
the 101 recall points 0, 0.01, ..., 1 of the precision at the first prediction
whose recall reaches the point (0 where none does).
* every GT found, no FP above the last TP: AP 1.
* two GT, TP then FP (one missed): recall .5 from the first prediction, so the
  51 points 0 ... 0.50 read 1, the 50 above read 0 -> 51/101.
* two GT, FP then TP (one missed): precision [0, .5] -> [.5, .5]; 51 points
  read .5 -> 25.5/101.
* one GT, FP then TP: precision [0, .5] -> [.5, .5], every point reads .5 -> 0.5.
"""

import json

import numpy as np
import pytest
from rebar_synth.inspection import instance_metrics
from rebar_synth.common.errors import UserError
from rebar_synth.inspection.instance_metrics import (
    Prediction,
    evaluate,
    load_prediction,
    prediction_from_instances,
)
from rebar_synth.truth.labels import SEMANTIC_CLASSES

CLASSES = instance_metrics.PRODUCT_CLASSES
MAIN, TIE = 2, 4
GROUND = 1


def _scene(*instances, ground=200):
    """Per-point GT: consecutive blocks of (size, class), ids 1, 2, ..., then ``ground`` ground points."""
    gt_instance, gt_semantic = [], []
    for instance_id, (size, class_id) in enumerate(instances, start=1):
        gt_instance += [instance_id] * size
        gt_semantic += [class_id] * size
    gt_instance += [0] * ground
    gt_semantic += [GROUND] * ground
    return np.array(gt_instance), np.array(gt_semantic)


def _block(start, size):
    return np.arange(start, start + size)


def _prediction(*entries):
    """Prediction from (point indices, label, score) triples."""
    return Prediction(masks=[m for m, _, _ in entries], labels=np.array([label for _, label, _ in entries]),
                      scores=np.array([score for _, _, score in entries], dtype=float))


def _main(result):
    return result["classes"]["main"]


def _one_found_whole_one_in_part(whole_score, part_score):
    """Main-class scores of GT A = points 0-199 and B = 200-399, predicted as all of A (IoU 1) and
    140 points of B (IoU 140/200 = 0.7)."""
    gt_instance, gt_semantic = _scene((200, MAIN), (200, MAIN))
    prediction = _prediction((_block(0, 200), MAIN, whole_score), (_block(200, 140), MAIN, part_score))
    return _main(evaluate(gt_instance, gt_semantic, prediction, CLASSES))


def test_perfect_prediction_scores_100_everywhere():
    gt_instance, gt_semantic = _scene((200, MAIN), (300, MAIN), (150, TIE), (120, 3))
    prediction = prediction_from_instances(gt_instance, gt_semantic)
    result = evaluate(gt_instance, gt_semantic, prediction, CLASSES)
    for name in ("main", "tie", "distribution"):
        for key in instance_metrics.METRIC_KEYS:
            assert result["classes"][name][key] == pytest.approx(100.0), (name, key)
    for summary in (result["all"], result["mean"]):
        for key in instance_metrics.METRIC_KEYS:
            assert summary[key] == pytest.approx(100.0), key
    assert result["classes"]["main"]["gt_instances"] == 2
    assert result["all"]["gt_instances"] == 4
    json.dumps(result, allow_nan=False)  # NaN must have become None


def test_lower_iou_on_the_lower_score_costs_the_high_thresholds():
    # Prediction 1 is A (IoU 1, score 0.9); prediction 2 is 140 points of B (IoU 0.7, score 0.8).
    # IoU 0.50-0.65: both match -> AP 1.  IoU 0.70-0.95 (0.7 is not > 0.7): only the
    # higher-scored matches, prediction 2 is a FP -> AP 0.5.
    # ScanNet (9): (4 + 5 * 0.5) / 9 = 6.5 / 9.  COCO: both found at 0.50-0.65 (1), TP then
    # FP with one missed at 0.70-0.95 (51/101): (4 + 6 * 51 / 101) / 10.
    main = _one_found_whole_one_in_part(whole_score=0.9, part_score=0.8)
    assert main["ap_coco"] == pytest.approx(100 * (4 + 6 * 51 / 101) / 10, abs=1e-9)
    assert main["ap_scannet"] == pytest.approx(100 * 6.5 / 9, abs=1e-9)
    assert main["ap50"] == pytest.approx(100.0, abs=1e-9)
    assert main["ap25"] == pytest.approx(100.0, abs=1e-9)
    assert main["precision50"] == pytest.approx(100.0) and main["recall50"] == pytest.approx(100.0)


def test_false_positive_scoring_above_a_true_positive():
    # As above with the scores swapped: at IoU 0.70-0.95 the unmatched prediction 2
    # (score 0.9) outranks the TP (0.8) -> AP 0.125 (module docstring).
    # ScanNet: (4 + 5 * 0.125) / 9 = 4.625 / 9.  COCO: FP then TP at 0.70-0.95 (25.5/101):
    # (4 + 6 * 25.5 / 101) / 10.
    main = _one_found_whole_one_in_part(whole_score=0.8, part_score=0.9)
    assert main["ap_coco"] == pytest.approx(100 * (4 + 6 * 25.5 / 101) / 10, abs=1e-9)
    assert main["ap_scannet"] == pytest.approx(100 * 4.625 / 9, abs=1e-9)
    assert main["ap50"] == pytest.approx(100.0, abs=1e-9)


def test_second_prediction_on_a_matched_gt_is_a_false_positive():
    # One GT (0-199).  Prediction 1: 180 of its points (IoU 0.9), score 0.95;
    # prediction 2: all of it (IoU 1), score 0.9.
    # IoU 0.50-0.85: prediction 1 takes the GT, prediction 2 is a duplicate FP at 0.9:
    #   entries 0.9 (FP), 0.95 (TP): p = [.5, 1, 1], r = [1, 1, 0], steps [0, .5, .5] -> AP 1.
    # IoU 0.90, 0.95: prediction 2 is the TP (0.9), prediction 1 an unmatched FP (0.95):
    #   p = [.5, 0, 1], r = [1, 0, 0], steps [.5, .5, 0] -> AP 0.25.
    # ScanNet: (8 + 0.25) / 9.  At IoU 0.5: 1 TP, 1 FP.
    # COCO: 0.50-0.85 TP then FP (1); 0.90, 0.95 FP then TP (0.5): (8 + 2 * 0.5) / 10 = 0.9.
    gt_instance, gt_semantic = _scene((200, MAIN))
    prediction = _prediction((_block(0, 180), MAIN, 0.95), (_block(0, 200), MAIN, 0.9))
    main = _main(evaluate(gt_instance, gt_semantic, prediction, CLASSES))
    assert main["ap_coco"] == pytest.approx(90.0, abs=1e-9)
    assert main["ap_scannet"] == pytest.approx(100 * 8.25 / 9, abs=1e-9)
    assert main["precision50"] == pytest.approx(50.0, abs=1e-9)
    assert main["recall50"] == pytest.approx(100.0, abs=1e-9)


def _scores(prediction, gt=None, min_region_size=100):
    """Main-class metrics of ``prediction`` against ``gt`` = (gt_instance, gt_semantic)."""
    return _main(evaluate(*gt, prediction, CLASSES, min_region_size=min_region_size))


def _assert_metrics(metrics, **expected):
    for key, value in expected.items():
        assert metrics[key] == pytest.approx(value, abs=1e-9), key


# ScanNet's matching on constructed cases.  Each docstring pattern named below is
# at the top of this file; "ScanNet" is ap_scannet over its 9 thresholds 0.50-0.90.

def test_merge_of_two_bars_takes_only_the_first():
    # GT A = 0-299 (300 points), B = 300-399 (100 points: counted, ScanNet's ">= 100").
    # One prediction M = 0-399, score 0.9: IoU with A 300/400 = 0.75, with B 100/400 = 0.25.
    # 0.25 and 0.50-0.70: M takes A (B: 0.25 is not > 0.25, and M is taken) -> one TP, B
    #   missed -> AP 0.5.  0.75-0.90: M hits nothing, none of it is void -> a lone FP, both
    #   missed -> AP 0.  ScanNet: 5 * 0.5 / 9.  COCO: 0.50-0.70 TP then nothing, one of two
    #   GT found (51/101); 0.75-0.95: 0 -> 5 * 51 / 101 / 10.
    gt = _scene((300, MAIN), (100, MAIN))
    _assert_metrics(_scores(_prediction((_block(0, 400), MAIN, 0.9)), gt), gt_instances=2,
                    ap_scannet=100 * 2.5 / 9, ap50=50.0, ap25=50.0, precision50=100.0, recall50=50.0,
                    ap_coco=100 * 5 * 51 / 101 / 10)


def test_split_of_one_bar_is_a_true_and_a_false_positive():
    # GT A = 0-399.  P1 = 0-239 (IoU 0.6, score 0.9), P2 = 240-399 (IoU 0.4, score 0.8).
    # 0.50, 0.55: P1 takes A; P2 hits nothing -> FP below the TP -> AP 1.
    # 0.60-0.90: P1's 0.6 is not > 0.6 -> two FP, A missed -> AP 0.
    # 0.25: P1 (first given) takes A; P2 (IoU 0.4) is a second hit -> FP at 0.8 -> AP 1.
    # ScanNet: 2 / 9.  COCO: 0.50, 0.55 TP then FP (1), else 0 -> 2 / 10.
    gt = _scene((400, MAIN))
    split = _prediction((_block(0, 240), MAIN, 0.9), (_block(240, 160), MAIN, 0.8))
    _assert_metrics(_scores(split, gt), ap_scannet=100 * 2 / 9, ap50=100.0, ap25=100.0,
                    precision50=50.0, recall50=100.0, ap_coco=20.0)


def test_dropped_bar_halves_recall():
    # GT A = 0-199, B = 200-399; only A predicted (IoU 1, score 0.9): one TP, B missed at
    # every threshold -> AP 0.5 everywhere.  COCO: one of two GT found -> 51/101.
    gt = _scene((200, MAIN), (200, MAIN))
    _assert_metrics(_scores(_prediction((_block(0, 200), MAIN, 0.9)), gt), ap_scannet=50.0, ap50=50.0,
                    ap25=50.0, precision50=100.0, recall50=50.0, ap_coco=100 * 51 / 101)


@pytest.mark.parametrize("whole_first", [True, False])
def test_duplicate_at_lower_score_costs_no_ap_in_either_order(whole_first):
    # GT A = 0-199.  Whole = 0-199 (IoU 1, score 0.9); part = 0-179 (IoU 0.9, score 0.6).
    # 0.25, 0.50-0.85: whichever is given first takes A, the other is a second hit.  ScanNet's
    #   TP carries the higher score of the two (0.9), the FP the lower (0.6), so the order
    #   does not matter: FP below the TP -> AP 1.  (Had the TP kept the taker's score, part
    #   first would put the FP at 0.9 above the TP at 0.6: AP 0.25.)
    # 0.90: part's 0.9 is not > 0.9 -> whole takes A, part is a lone FP at 0.6 -> AP 1.
    # COCO: whole (0.9) first takes A at every threshold, part is a FP below it -> 1.
    gt = _scene((200, MAIN))
    whole, part = (_block(0, 200), MAIN, 0.9), (_block(0, 180), MAIN, 0.6)
    prediction = _prediction(whole, part) if whole_first else _prediction(part, whole)
    _assert_metrics(_scores(prediction, gt), ap_scannet=100.0, ap50=100.0, ap25=100.0,
                    precision50=50.0, recall50=100.0, ap_coco=100.0)


# One prediction over two bars: GT A = 0-199, B = 200-399; exact = 0-199 (score 0.9) and
# wide = 0-399 (score 0.8, IoU 0.5 with A and with B).
# IoU 0.50-0.90, either order: wide hits nothing (0.5 is not > 0.5) and has no void -> FP
#   at 0.8 below the TP at 0.9, B missed -> AP 0.5.  COCO (0.50-0.95) likewise: 51/101.
# IoU 0.25, exact given first: exact takes A, wide is A's second hit (FP at 0.8, not marked
#   taken), then wide takes B (TP at 0.8).  Entries FP .8, TP .8, TP .9, nothing missed:
#   at .8: TP 2, FP 1 -> p 2/3, r 1; at .9: TP 1, FP 0, FN 1 -> p 1, r .5; then (1, 0).
#   r' = [1, 1, .5, 0, 0], steps [.25, .5, .25] -> AP 2/3 * .25 + .5 + .25 = 11/12.
# IoU 0.25, wide given first: wide takes A (marked taken), exact is A's second hit: the TP
#   carries 0.9, the FP 0.8.  B's only hit, wide, is taken -> B missed: the
#   "only the higher-scored one matched" pattern -> AP 0.5.
# Greedy by score (the COCO rule) would always let exact take A first: 11/12 at 0.25.
@pytest.mark.parametrize("exact_first, ap25", [(True, 100 * 11 / 12), (False, 50.0)])
def test_one_prediction_over_two_bars_scannet_follows_the_order_given(exact_first, ap25):
    gt = _scene((200, MAIN), (200, MAIN))
    exact, wide = (_block(0, 200), MAIN, 0.9), (_block(0, 400), MAIN, 0.8)
    prediction = _prediction(exact, wide) if exact_first else _prediction(wide, exact)
    _assert_metrics(_scores(prediction, gt), ap25=ap25, ap_scannet=50.0, ap50=50.0,
                    precision50=50.0, recall50=50.0, ap_coco=100 * 51 / 101)


# Tied scores: GT A = 0-199; whole = 0-199 (IoU 1) and part = 0-179 (IoU 0.9), both 0.7.
# ScanNet, either order, every threshold: one TP and one FP (a second hit, or part
#   unmatched at 0.90), both at 0.7: one PR point -> AP 0.75.
# COCO sorts stably, so the tie keeps the order given.  Whole first: TP then FP at every
#   threshold -> 1.  Part first: at 0.50-0.85 part takes A (TP then FP -> 1); at 0.90, 0.95
#   part hits nothing: FP then TP -> 0.5.  (8 + 2 * 0.5) / 10 = 0.9.
@pytest.mark.parametrize("whole_first, ap_coco", [(True, 100.0), (False, 90.0)])
def test_tied_scores_are_one_scannet_point_and_keep_the_given_order_in_coco(whole_first, ap_coco):
    gt = _scene((200, MAIN))
    whole, part = (_block(0, 200), MAIN, 0.7), (_block(0, 180), MAIN, 0.7)
    prediction = _prediction(whole, part) if whole_first else _prediction(part, whole)
    _assert_metrics(_scores(prediction, gt), ap_scannet=75.0, ap50=75.0, ap25=75.0,
                    precision50=50.0, recall50=100.0, ap_coco=ap_coco)


def test_small_gt_is_ignored_and_a_prediction_on_it_is_no_false_positive():
    # GT A (0-199) counts; GT S (200-249, 50 points) is below min_region_size 100.
    # Prediction 2 = S + 60 ground points (110 points, score above the TP): IoU with S
    # 50/110 < 0.5, so unmatched at 0.5+, but all of it lies on small GT or void
    # (110/110 > threshold) -> ignored.  Were it a FP it would cost AP (0.25 pattern).
    gt_instance, gt_semantic = _scene((200, MAIN), (50, MAIN))
    prediction = _prediction((_block(0, 200), MAIN, 0.9), (_block(200, 110), MAIN, 0.95))
    main = _main(evaluate(gt_instance, gt_semantic, prediction, CLASSES))
    assert main["gt_instances"] == 1
    for key in instance_metrics.METRIC_KEYS:
        assert main[key] == pytest.approx(100.0, abs=1e-9), key

    # With min_region_size 10, S counts as GT and only the 60 ground points are void:
    # share 60/110 = 0.545, compared (as ScanNet does) with the threshold itself.
    # IoU 0.50: 0.545 > 0.5 -> ignored; S missed: one TP, recall 1/2 -> AP 0.5 (p [1, 1], r [.5, 0]).
    # IoU 0.55-0.95: 0.545 <= threshold -> a FP above the TP -> the 0.125 pattern.
    # IoU 0.25: 50/110 > 0.25 matches S -> AP 1.  COCO, same ignore rule: at 0.50 one TP
    # of two GT (51/101), at 0.55-0.95 FP then TP (25.5/101): (51 + 9 * 25.5) / 1010.
    main = _main(evaluate(gt_instance, gt_semantic, prediction, CLASSES, min_region_size=10))
    assert main["gt_instances"] == 2
    assert main["ap50"] == pytest.approx(50.0, abs=1e-9)
    assert main["ap_coco"] == pytest.approx(100 * (51 + 9 * 25.5) / 1010, abs=1e-9)
    assert main["ap25"] == pytest.approx(100.0, abs=1e-9)
    assert main["recall50"] == pytest.approx(50.0) and main["precision50"] == pytest.approx(100.0)


def test_void_points_are_ignored_but_other_classes_are_not():
    # As mmdet3d: points in no GT instance of an evaluated class (here ground) are void,
    # so a prediction lying on ground is ignored.  One lying on a tie GT while labelled
    # main is a main FP (tie points are not void) and, scoring above the TP, costs AP.
    gt_instance, gt_semantic = _scene((200, MAIN), (200, TIE), ground=200)
    on_ground = _prediction((_block(0, 200), MAIN, 0.9), (_block(400, 200), MAIN, 0.95))
    assert _main(evaluate(gt_instance, gt_semantic, on_ground, CLASSES))["ap50"] == pytest.approx(100.0)
    on_tie = _prediction((_block(0, 200), MAIN, 0.9), (_block(200, 200), MAIN, 0.95))
    result = evaluate(gt_instance, gt_semantic, on_tie, CLASSES)
    # One GT, TP at 0.9, FP at 0.95: the 0.25 pattern of the duplicate test.
    assert _main(result)["ap50"] == pytest.approx(25.0, abs=1e-9)
    assert result["classes"]["tie"]["ap50"] == 0.0  # tie has GT but no tie prediction
    # Class-agnostic, the "main" prediction on the tie GT is a match.
    assert result["all"]["ap50"] == pytest.approx(100.0)


def test_class_without_gt_is_none_and_left_out_of_the_mean():
    # main: perfect (100); tie: GT but no prediction (0); chair: a prediction but no GT (None).
    gt_instance, gt_semantic = _scene((200, MAIN), (200, TIE))
    prediction = _prediction((_block(0, 200), MAIN, 0.9), (_block(400, 150), 6, 0.5))
    result = evaluate(gt_instance, gt_semantic, prediction, CLASSES)
    chair = result["classes"]["chair"]
    assert chair["gt_instances"] == 0
    assert all(chair[key] is None for key in instance_metrics.METRIC_KEYS)
    assert result["classes"]["distribution"]["ap_coco"] is None
    assert result["classes"]["tie"]["ap_coco"] == 0.0
    assert result["classes"]["tie"]["precision50"] is None  # no tie prediction: undefined
    assert result["mean"]["ap_coco"] == pytest.approx(50.0)  # (100 + 0) / 2
    assert result["mean"]["recall50"] == pytest.approx(50.0)
    assert result["mean"]["precision50"] == pytest.approx(100.0)  # tie's None is left out
    assert set(result["conventions"]) >= {"ap_coco", "ap_scannet"}


def test_iou_exactly_at_a_threshold_does_not_match():
    # 100 of 200 points: IoU exactly 0.5 -> no match at 0.5 (a lone FP: AP 0), a match at 0.25.
    gt_instance, gt_semantic = _scene((200, MAIN))
    half = _main(evaluate(gt_instance, gt_semantic, _prediction((_block(0, 100), MAIN, 1.0)), CLASSES))
    assert half["ap50"] == 0.0 and half["ap25"] == pytest.approx(100.0)
    assert half["precision50"] == 0.0 and half["recall50"] == 0.0
    # 150 of 200: IoU exactly 0.75 -> matches at 0.50-0.70 only: COCO 5/10, ScanNet 5/9.
    three_quarters = _main(evaluate(gt_instance, gt_semantic, _prediction((_block(0, 150), MAIN, 1.0)), CLASSES))
    assert three_quarters["ap_coco"] == pytest.approx(50.0, abs=1e-9)
    assert three_quarters["ap_scannet"] == pytest.approx(500 / 9, abs=1e-9)


def test_predictions_below_the_region_size_are_dropped():
    # ScanNet skips predictions under min_region_size points: a 99-point FP changes nothing.
    gt_instance, gt_semantic = _scene((200, MAIN), (200, MAIN))
    prediction = _prediction((_block(0, 200), MAIN, 0.5), (_block(200, 99), MAIN, 0.9))
    main = _main(evaluate(gt_instance, gt_semantic, prediction, CLASSES))
    assert main["precision50"] == pytest.approx(100.0) and main["recall50"] == pytest.approx(50.0)


def test_gt_class_is_the_majority_semantic_and_masks_may_be_boolean():
    gt_instance, gt_semantic = _scene((200, MAIN))
    gt_semantic[:10] = TIE  # a few stray labels do not make the instance a tie
    mask = np.zeros(gt_instance.size, bool)
    mask[:200] = True
    result = evaluate(gt_instance, gt_semantic, _prediction((mask, MAIN, 1.0)), CLASSES)
    assert _main(result)["ap_coco"] == pytest.approx(100.0)
    assert result["classes"]["tie"]["gt_instances"] == 0


def test_unlabelled_instances_still_score_class_agnostic():
    gt_instance, gt_semantic = _scene((200, MAIN), (200, TIE))
    result = evaluate(gt_instance, gt_semantic, prediction_from_instances(gt_instance), CLASSES)
    assert result["all"]["ap_coco"] == pytest.approx(100.0)
    assert _main(result)["ap_coco"] == 0.0


def test_prediction_masks_outside_the_sample_are_refused():
    gt_instance, gt_semantic = _scene((200, MAIN))
    with pytest.raises(UserError, match="point index 400"):
        evaluate(gt_instance, gt_semantic, _prediction((np.array([5, 400]), MAIN, 1.0)), CLASSES)


def test_product_classes_match_the_semantic_table():
    assert instance_metrics.PRODUCT_CLASSES == {k: v for k, v in SEMANTIC_CLASSES.items() if k >= 2}


# ---------------------------------------------------------------- loaders

IDS = np.array([0, 1, 1, 2, 2, 2, -1, 0])


def _mask_sets(prediction):
    return [sorted(m.tolist()) for m in prediction.masks]


def test_per_point_ids_npy(tmp_path):
    path = tmp_path / "pred.npy"
    np.save(path, IDS)
    prediction = load_prediction(path, IDS.size)
    assert _mask_sets(prediction) == [[1, 2], [3, 4, 5]]
    assert prediction.labels.tolist() == [-1, -1] and prediction.scores.tolist() == [1.0, 1.0]


def test_per_point_ids_txt(tmp_path):
    path = tmp_path / "pred.txt"
    path.write_text("\n".join(str(i) for i in IDS) + "\n")
    assert _mask_sets(load_prediction(path, IDS.size)) == [[1, 2], [3, 4, 5]]


def test_per_point_npz_with_semantic_and_scores(tmp_path):
    path = tmp_path / "pred.npz"
    semantic = np.array([0, 2, 2, 4, 4, 2, 1, 0])
    score = np.array([0, 0.2, 0.4, 0.9, 0.6, 0.3, 0, 0])
    np.savez(path, instance=IDS, semantic=semantic, score=score)
    prediction = load_prediction(path, IDS.size)
    assert prediction.labels.tolist() == [2, 4]  # instance 2 is mostly tie
    assert prediction.scores == pytest.approx([0.3, 0.6])

    np.savez(path, instance=IDS, score_ids=np.array([2, 1]), score_values=np.array([0.7, 0.1]))
    assert load_prediction(path, IDS.size).scores == pytest.approx([0.1, 0.7])
    np.savez(path, instance=IDS, score_ids=np.array([2]), score_values=np.array([0.7]))
    with pytest.raises(UserError, match=r"pred.npz: instances \[1\] have no entry"):
        load_prediction(path, IDS.size)


def test_oneformer3d_npz(tmp_path):
    path = tmp_path / "oneformer.npz"
    masks = np.zeros((2, 8), np.uint8)
    masks[0, [1, 2]] = 1
    masks[1, [3, 4, 5]] = 1
    np.savez(path, pts_instance_mask=masks, instance_labels=np.array([0, 2]), instance_scores=np.array([0.8, 0.4]))
    prediction = load_prediction(path, 8, label_offset=2)
    assert _mask_sets(prediction) == [[1, 2], [3, 4, 5]]
    assert prediction.labels.tolist() == [2, 4] and prediction.scores == pytest.approx([0.8, 0.4])

    np.savez(path, pred_instance_masks=masks.astype(bool), pred_instance_labels=np.array([2, 4]),
             pred_instance_scores=np.array([0.8, 0.4]))
    assert load_prediction(path, 8).labels.tolist() == [2, 4]
    with pytest.raises(UserError, match=r"oneformer.npz: 'pred_instance_masks' has shape \(2, 8\) .* 9 points"):
        load_prediction(path, 9)


def test_loaded_prediction_evaluates(tmp_path):
    gt_instance, gt_semantic = _scene((200, MAIN), (150, TIE))
    path = tmp_path / "pred.npz"
    np.savez(path, instance=gt_instance, semantic=gt_semantic)
    result = evaluate(gt_instance, gt_semantic, load_prediction(path, gt_instance.size), CLASSES)
    assert result["mean"]["ap_coco"] == pytest.approx(100.0)


def test_wrong_length_is_refused(tmp_path):
    path = tmp_path / "pred.npy"
    np.save(path, np.ones(1200, np.int64))
    with pytest.raises(UserError, match=r"^pred.npy: 1200 per-point ids for a sample of 1500 points; "
                                        r"allowed: exactly 1500$"):
        load_prediction(path, 1500)


def test_bad_files_are_refused(tmp_path):
    with pytest.raises(UserError, match=r"pred.ply: unknown prediction format '.ply'; allowed: .npy"):
        load_prediction(tmp_path / "pred.ply", 10)
    with pytest.raises(UserError, match="no such file"):
        load_prediction(tmp_path / "missing.npy", 10)
    garbage = tmp_path / "pred.txt"
    garbage.write_text("1\nfoo\n")
    with pytest.raises(UserError, match="pred.txt: not readable as integers"):
        load_prediction(garbage, 2)
    broken = tmp_path / "broken.npy"
    broken.write_bytes(b"not numpy")
    with pytest.raises(UserError, match="broken.npy: not a readable .npy array"):
        load_prediction(broken, 2)
    floats = tmp_path / "floats.npy"
    np.save(floats, np.zeros(2))
    with pytest.raises(UserError, match="floats.npy: per-point ids have type float64; allowed: integers"):
        load_prediction(floats, 2)
    unknown = tmp_path / "unknown.npz"
    np.savez(unknown, something=np.zeros(2))
    with pytest.raises(UserError, match=r"unknown.npz: holds arrays \['something'\]"):
        load_prediction(unknown, 2)
