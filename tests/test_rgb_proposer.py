"""The RGB-only object proposer (``perception.objects.AppearanceProposer``):
objects in the first RGB frame by their contrast with the table, and the
RGB-only plan it makes possible without first-frame boxes."""

import numpy as np
import pytest

from benchmarks.plan_accuracy import gt_boxes
from benchmarks.rgb_proposer import box_iou, mask_box
from orion_drake.errors import OrionError
from orion_drake.perception.objects import AppearanceProposer, FirstFrame
from orion_drake.planning.build_plan import PlanConfig, build_plan
from orion_drake.tasks import TASKS
from orion_drake.video import CameraInfo, DemoWriter, open_demo
from tests.test_plan_generation import _copy_frames


def _truth(demo_path):
    demo = open_demo(demo_path)
    return demo, dict(gt_boxes(demo, TASKS["mug_on_coaster"]()))


@pytest.mark.parametrize("setting", ["kitchen", "office", "outdoor"])
def test_the_objects_on_the_table_are_found_by_their_contrast_with_it(demos, setting):
    demo, truth = _truth(demos[setting])
    proposals = AppearanceProposer().propose(FirstFrame(demo.rgb(0), None, demo.camera.K, None))
    boxes = [mask_box(p.mask) for p in proposals]
    for name, box in truth.items():
        assert max(box_iou(box, b) for b in boxes) >= 0.5, (setting, name, box, boxes)
    # Besides them, at most the scene's few props (distractors on the table).
    assert len(proposals) <= len(truth) + 5


def test_an_rgb_only_video_is_planned_without_boxes(demos, tmp_path):
    """The kitchen demo without its depth and without boxes: its first step
    is the mug onto the coaster, the objects found by the proposer. (The
    board the arm passes over is proposed too and, its keypoints dragged by
    the arm, may give a second step of its own: docs/real_videos.md.)"""
    demo, truth = _truth(demos["kitchen"])
    path = _copy_frames(demos["kitchen"], tmp_path / "rgb", range(demo.num_frames), keep_depth=False)
    plan, art = build_plan(path, PlanConfig(objects="appearance"))
    step = plan.steps[0]
    for object_id, name in ((step.target, "mug"), (step.reference, "coaster")):
        mask = art.masks0[art.relevant[int(object_id[1:])]]
        assert box_iou(truth[name], mask_box(mask)) >= 0.5, (name, truth[name])


def test_without_a_table_in_view_the_proposer_asks_for_boxes():
    grey = np.full((480, 640, 3), 128, np.uint8)
    with pytest.raises(OrionError, match="--boxes"):
        AppearanceProposer().propose(FirstFrame(grey, None, np.eye(3), None))
    # A person's clothes and the floor in the bottom middle: not one surface.
    mixed = grey.copy()
    mixed[360:, :320] = (200, 90, 40)
    mixed[360:, 320:] = (40, 60, 90)
    with pytest.raises(OrionError, match="not one surface.*--boxes"):
        AppearanceProposer().propose(FirstFrame(mixed, None, np.eye(3), None))


def test_an_rgb_only_video_where_the_proposer_finds_nothing_asks_for_boxes(demos, tmp_path):
    """A bare table below a wall (the kitchen demo's table colour): a table
    is found but nothing on it, one error naming the folder and --boxes."""
    demo = open_demo(demos["kitchen"])
    frame = np.empty_like(demo.rgb(0))
    frame[:] = demo.rgb(0)[-40:, 280:360].reshape(-1, 3).mean(axis=0).astype(np.uint8)
    frame[: frame.shape[0] * 2 // 5] = 200
    assert AppearanceProposer().propose(FirstFrame(frame, None, demo.camera.K, None)) == []
    camera = CameraInfo(**{**demo.camera.__dict__, "depth_scale": None})
    path = tmp_path / "bare"
    with DemoWriter(path, camera, with_depth=False) as writer:
        for _ in range(30):
            writer.add_frame(frame, None)
    with pytest.raises(OrionError, match=r"bare.*no objects found.*--boxes"):
        build_plan(path, PlanConfig(objects="appearance"))
