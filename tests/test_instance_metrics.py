"""ScanNet-protocol instance AP: hand-computed cases and the prediction loaders.

Hand computation of ScanNet's AP (``_average_precision``): sort the entries
by ascending score; at each unique score s, TP = true entries scoring >= s,
FP = the other entries scoring >= s, FN = true entries below s + GT never
matched.  Append (precision 1, recall 0).  With r the recall list,
r' = [r0] + r + [0] and step_i = (r'_i - r'_{i+2}) / 2; AP = sum p_i * step_i.

The three patterns of two GT instances that the cases below use:
* both matched (scores 0.8, 0.9): p = [1, 1, 1], r = [1, .5, 0],
  steps [.25, .5, .25] -> AP 1.
* only the higher-scored one matched (TP 0.9, FP 0.8, one GT missed):
  p = [.5, 1, 1], r = [.5, .5, 0], steps [0, .25, .25] -> AP 0.5.
* only the lower-scored one matched (TP 0.8, FP 0.9, one GT missed):
  p = [.5, 0, 1], r = [.5, 0, 0], steps [.25, .25, 0] -> AP 0.125.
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
    # COCO (10): (4 * 1 + 6 * 0.5) / 10 = 0.7; ScanNet (9): (4 + 5 * 0.5) / 9 = 6.5 / 9.
    main = _one_found_whole_one_in_part(whole_score=0.9, part_score=0.8)
    assert main["ap_coco"] == pytest.approx(70.0, abs=1e-9)
    assert main["ap_scannet"] == pytest.approx(100 * 6.5 / 9, abs=1e-9)
    assert main["ap50"] == pytest.approx(100.0, abs=1e-9)
    assert main["ap25"] == pytest.approx(100.0, abs=1e-9)
    assert main["precision50"] == pytest.approx(100.0) and main["recall50"] == pytest.approx(100.0)


def test_false_positive_scoring_above_a_true_positive():
    # As above with the scores swapped: at IoU 0.70-0.95 the unmatched prediction 2
    # (score 0.9) outranks the TP (0.8) -> AP 0.125 (module docstring).
    # COCO: (4 + 6 * 0.125) / 10 = 0.475; ScanNet: (4 + 5 * 0.125) / 9 = 4.625 / 9.
    main = _one_found_whole_one_in_part(whole_score=0.8, part_score=0.9)
    assert main["ap_coco"] == pytest.approx(47.5, abs=1e-9)
    assert main["ap_scannet"] == pytest.approx(100 * 4.625 / 9, abs=1e-9)
    assert main["ap50"] == pytest.approx(100.0, abs=1e-9)


def test_second_prediction_on_a_matched_gt_is_a_false_positive():
    # One GT (0-199).  Prediction 1: 180 of its points (IoU 0.9), score 0.95;
    # prediction 2: all of it (IoU 1), score 0.9.
    # IoU 0.50-0.85: prediction 1 takes the GT, prediction 2 is a duplicate FP at 0.9:
    #   entries 0.9 (FP), 0.95 (TP): p = [.5, 1, 1], r = [1, 1, 0], steps [0, .5, .5] -> AP 1.
    # IoU 0.90, 0.95: prediction 2 is the TP (0.9), prediction 1 an unmatched FP (0.95):
    #   p = [.5, 0, 1], r = [1, 0, 0], steps [.5, .5, 0] -> AP 0.25.
    # COCO: (8 + 2 * 0.25) / 10 = 0.85; ScanNet: (8 + 0.25) / 9.  At IoU 0.5: 1 TP, 1 FP.
    gt_instance, gt_semantic = _scene((200, MAIN))
    prediction = _prediction((_block(0, 180), MAIN, 0.95), (_block(0, 200), MAIN, 0.9))
    main = _main(evaluate(gt_instance, gt_semantic, prediction, CLASSES))
    assert main["ap_coco"] == pytest.approx(85.0, abs=1e-9)
    assert main["ap_scannet"] == pytest.approx(100 * 8.25 / 9, abs=1e-9)
    assert main["precision50"] == pytest.approx(50.0, abs=1e-9)
    assert main["recall50"] == pytest.approx(100.0, abs=1e-9)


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
    # IoU 0.25: 50/110 > 0.25 matches S -> AP 1.  COCO: (0.5 + 9 * 0.125) / 10 = 0.1625.
    main = _main(evaluate(gt_instance, gt_semantic, prediction, CLASSES, min_region_size=10))
    assert main["gt_instances"] == 2
    assert main["ap50"] == pytest.approx(50.0, abs=1e-9)
    assert main["ap_coco"] == pytest.approx(16.25, abs=1e-9)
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
