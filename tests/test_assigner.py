"""Task-aligned assignment on hand-made geometry: which points are positives, how a point claimed by two
targets is settled, the normalised class targets, tiny boxes, and images without targets."""

import torch

from transvisdrone.assigner import TaskAlignedAssigner
from transvisdrone.ops import anchor_points

POINTS = anchor_points(4, 4, 8, torch.device("cpu"), torch.float32)  # 16 points, centres 4, 12, 20, 28 px


def index(x: float, y: float) -> int:
    return int(((POINTS[:, 0] == x) & (POINTS[:, 1] == y)).nonzero())


def assign(boxes_per_point, scores, gt_boxes, gt_labels, topk=2, valid=None):
    gt_boxes = torch.tensor(gt_boxes, dtype=torch.float32)[None]
    labels = torch.tensor(gt_labels)[None]
    valid = torch.ones_like(labels, dtype=torch.bool) if valid is None else torch.tensor(valid)[None]
    return TaskAlignedAssigner(topk=topk)(scores[None], boxes_per_point[None], POINTS, labels, gt_boxes, valid)


def test_positives_are_the_top_k_of_the_points_inside_the_box():
    target = [0.0, 0.0, 16.0, 16.0]  # holds the centres (4, 4), (12, 4), (4, 12), (12, 12)
    boxes = torch.tensor(target).repeat(16, 1)  # every point predicts the target exactly ...
    heights = {(4, 4): 16 * 0.8, (12, 4): 16.0, (4, 12): 16 * 0.6, (12, 12): 16 * 0.4}
    for (x, y), h in heights.items():  # ... but those inside, at IoU 0.8, 1, 0.6, 0.4
        boxes[index(x, y), 3] = h
    result = assign(boxes, torch.full((16, 1), 0.5), [target], [0], topk=2)
    positives = set(result.foreground[0].nonzero().flatten().tolist())
    assert positives == {index(12, 4), index(4, 4)}  # perfect boxes outside the target do not count
    torch.testing.assert_close(result.boxes_xyxy[0, index(4, 4)], torch.tensor(target))
    # normalised metric: the best positive gets the best IoU (1), the other t / max t = 0.8^6
    assert abs(result.scores[0, index(12, 4), 0] - 1.0) < 1e-5
    assert abs(result.scores[0, index(4, 4), 0] - 0.8**6) < 1e-5
    assert result.scores[0].sum() < 1.0 + 0.8**6 + 1e-5  # nothing else is a class target


def test_a_point_claimed_by_two_targets_goes_to_the_higher_iou_not_the_higher_metric():
    a, b = [0.0, 0.0, 16.0, 16.0], [0.0, 0.0, 16.0, 17.0]  # both hold the same four centres
    boxes = torch.tensor(b).repeat(16, 1)  # predicted: b exactly, IoU 0.94 with a
    scores = torch.tensor([0.9, 0.1]).repeat(16, 1)  # a's class far more likely: a has the higher metric
    result = assign(boxes, scores, [a, b], [0, 1], topk=4)
    shared = [index(4, 4), index(12, 4), index(4, 12), index(12, 12)]
    assert result.foreground[0].nonzero().flatten().tolist() == sorted(shared)
    for p in shared:
        torch.testing.assert_close(result.boxes_xyxy[0, p], torch.tensor(b))
        assert result.scores[0, p, 0] == 0 and result.scores[0, p, 1] > 0  # class targets of b alone


def test_no_targets_and_padding_give_no_positives():
    boxes, scores = torch.rand(16, 4) * 32, torch.rand(16, 1)
    empty = assign(boxes, scores, torch.zeros(0, 4).tolist(), [], valid=[])
    assert not empty.foreground.any() and empty.scores.sum() == 0 and empty.scores.shape == (1, 16, 1)
    padded = assign(boxes, scores, [[0.0, 0.0, 16.0, 16.0]], [0], valid=[False])
    assert not padded.foreground.any() and padded.scores.sum() == 0


def test_a_box_between_the_point_centres_takes_the_nearest_point():
    tiny = [13.0, 13.0, 15.0, 15.0]  # holds no centre; the nearest is (12, 12)
    result = assign(torch.tensor(tiny).repeat(16, 1), torch.full((16, 1), 0.5), [tiny], [0], topk=10)
    assert result.foreground[0].nonzero().flatten().tolist() == [index(12, 12)]
