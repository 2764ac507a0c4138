"""Scoring a plan against a synthetic demonstration's ground truth (gt.json and
the camera pose X_WC). Scoring only: plan generation never reads these."""

from __future__ import annotations

import dataclasses as dc

import numpy as np

from orion_drake.oog import ManipulationPlan
from orion_drake.planning.build_plan import PlanArtifacts

TOLERANCE_FRAMES = 5


@dc.dataclass
class PlanScore:
    event_errors: list[int]
    """|keyframe - event| of the nearest keyframe, for every gt motion start and end."""
    extra_keyframes: int
    """Keyframes farther than the tolerance from every gt motion start/end."""
    steps_correct: bool
    """Each gt step has a plan step with the right target and reference."""
    object_map: dict[str, str]
    """Plan object id -> gt object name."""
    median_keypoint_error_m: float | None
    """Median 3D error of the moved objects' keypoints while they move
    (gt motion start to end), over keypoints and frames."""

    @property
    def keyframes_ok(self) -> bool:
        return all(e <= TOLERANCE_FRAMES for e in self.event_errors) and self.extra_keyframes <= 1

    def to_json(self) -> dict:
        return dc.asdict(self) | {"keyframes_ok": self.keyframes_ok}


def score_plan(plan: ManipulationPlan, art: PlanArtifacts) -> PlanScore:
    demo = art.demo
    gt = demo.gt
    if gt is None or demo.camera.X_WC is None:
        raise ValueError(f"{demo.path}: scoring needs gt.json and X_WC in camera.json")
    X_WC = np.asarray(demo.camera.X_WC)
    X_CW = np.linalg.inv(X_WC)
    poses = {n: np.array(o["X_WO"], float).reshape(-1, 4, 4) for n, o in gt["objects"].items()}

    events = []
    for step in gt["steps"]:
        events += [step["motion_start_frame"], step["motion_end_frame"]]
    kf = np.array(plan.keyframes)
    errors = [int(np.min(np.abs(kf - e))) for e in events]
    extra = int(sum(np.min(np.abs(np.array(events) - k)) > TOLERANCE_FRAMES for k in kf))

    # Plan objects to gt objects: the nearest first-frame position; in an
    # RGB-only plan, first by name where an object carries a gt object's
    # name (the user's first-frame boxes name them; the keypoints' mean pixel
    # lies well above the object's origin at its bottom).
    K = demo.camera.K
    names = {o.id: o.name for o in plan.oogs[0].objects} if plan.oogs and not plan.has_depth else {}
    mapping: dict[str, str] = {oid: n for oid, n in names.items() if n in poses}
    taken = set(mapping.values())
    for i, k in enumerate(art.relevant):
        oid = f"o{i}"
        if oid in mapping:
            continue
        sel = art.tracks.object_index == k
        if plan.has_depth:
            p = art.tracks.p_C[0, sel].mean(axis=0)
            dist = {n: np.linalg.norm((X_CW @ P[0])[:3, 3][[0, 2]] - p[[0, 2]]) for n, P in poses.items()}
        else:
            # Pixels: within 40 px of the object's origin (at its bottom).
            uv = art.tracks.uv[0, sel].mean(axis=0)
            dist = {}
            for n, P in poses.items():
                c = (X_CW @ P[0])[:3, 3]
                dist[n] = np.linalg.norm(K[:2, :2] @ (c[:2] / c[2]) + K[:2, 2] - uv) / 400.0
        for n in sorted(dist, key=dist.get):
            if n not in taken and dist[n] < 0.1:
                mapping[oid] = n
                taken.add(n)
                break

    steps_ok = True
    for step in gt["steps"]:
        found = any(mapping.get(s.target) == step["target"] and
                    (mapping.get(s.reference) if s.reference else None) == step["reference"]
                    for s in plan.steps)
        steps_ok &= found

    median = None
    if plan.has_depth:
        errs = []
        for i, k in enumerate(art.relevant):
            name = mapping.get(f"o{i}")
            if name is None:
                continue
            spans = [(s["motion_start_frame"], s["motion_end_frame"]) for s in gt["steps"]
                     if s["target"] == name]
            if not spans:
                continue
            sel = art.tracks.object_index == k
            p0 = art.tracks.p_C[0, sel]
            P = poses[name]
            # The keypoints fixed on the object: carried by its true motion.
            p0_O = np.linalg.inv(P[0]) @ X_WC @ np.c_[p0, np.ones(len(p0))].T
            for t in (t for a, b in spans for t in range(a, b + 1)):
                truth = (X_CW @ P[t] @ p0_O)[:3].T
                errs.append(np.linalg.norm(art.tracks.p_C[t, sel] - truth, axis=1))
        median = float(np.median(np.concatenate(errs))) if errs else None
    return PlanScore(errors, extra, bool(steps_ok), mapping, median)


def rest_errors(plan: ManipulationPlan, art: PlanArtifacts) -> list[tuple[str, bool, float, float]]:
    """Per plan step (in order, against the gt steps): the gt target, whether
    the hand lets go, the distance (m) at the video's last frame between
    the target's tracked keypoint centroid and where the truth puts it (the
    goal the policy warps to), and the angle (deg) between the tracked and
    the true rotation of the target from the first frame to the step's last
    keyframe (the keypoints' end there is the goal's pose). Needs a plan with
    depth and gt.json."""
    demo = art.demo
    X_WC = np.asarray(demo.camera.X_WC, float).reshape(4, 4)
    T = demo.num_frames
    out = []
    for gt_step, step in zip(demo.gt["steps"], plan.steps):
        k = art.relevant[int(step.target[1:])]
        c0 = np.r_[art.tracks.p_C[0, art.tracks.object_index == k].mean(axis=0), 1.0]
        X0, X1 = (np.asarray(demo.gt["objects"][gt_step["target"]]["X_WO"][f], float).reshape(4, 4)
                  for f in (0, T - 1))
        truth = X1 @ np.linalg.inv(X0) @ X_WC @ c0
        tracked = X_WC @ art.tracks.X_C0C[k, T - 1] @ c0
        f = step.end_frame
        X_end = np.asarray(demo.gt["objects"][gt_step["target"]]["X_WO"][f], float).reshape(4, 4)
        R_true = (X_end @ np.linalg.inv(X0))[:3, :3]
        R_tracked = X_WC[:3, :3] @ art.tracks.X_C0C[k, f][:3, :3] @ X_WC[:3, :3].T
        turn = np.clip((np.trace(R_true.T @ R_tracked) - 1.0) / 2.0, -1.0, 1.0)
        out.append((gt_step["target"], step.release, float(np.linalg.norm(truth[:3] - tracked[:3])),
                    float(np.degrees(np.arccos(turn)))))
    return out


def lift_errors(plan: ManipulationPlan, art: PlanArtifacts) -> dict | None:
    """How well an RGB-only plan's metric 3D (``plan.lift``) matches the
    truth of its demo (gt.json, the true camera pose): ``normal_deg``, the
    angle between the estimated and the true table normals; ``scale``, the
    estimated camera height over the true one, less 1; ``relative_m``, per
    step with a reference (against the gt steps), the error of the target's
    horizontal offset from the reference at the step's end keyframe
    (footprint centres; each offset turned into the camera frame, where the
    two table frames' headings agree), m. None for a plan without a lift."""
    from orion_drake.policy.pose_warping import footprint_centre

    if plan.lift is None:
        return None
    demo = art.demo
    X_WC_true = np.asarray(demo.camera.X_WC, float).reshape(4, 4)
    up_true, up_plan = X_WC_true[2, :3], np.asarray(plan.X_WC)[2, :3]
    normal_deg = float(np.degrees(np.arccos(np.clip(up_true @ up_plan, -1.0, 1.0))))
    scale = plan.lift.camera_height / float(X_WC_true[2, 3]) - 1.0
    relative = []
    index = {g.frame: g for g in plan.oogs}
    for gt_step, step in zip(demo.gt["steps"], plan.steps):
        if step.reference is None or gt_step.get("reference") is None:
            continue
        g = index[step.end_frame]
        d_plan = footprint_centre(g.object(step.target).points_W) - \
            footprint_centre(g.object(step.reference).points_W)
        X = {n: np.asarray(demo.gt["objects"][n]["X_WO"][step.end_frame], float).reshape(4, 4)
             for n in (gt_step["target"], gt_step["reference"])}
        d_true = X[gt_step["target"]][:3, 3] - X[gt_step["reference"]][:3, 3]
        d_true[2] = d_plan[2] = 0.0
        v_plan = np.asarray(plan.X_WC)[:3, :3].T @ d_plan
        v_true = X_WC_true[:3, :3].T @ d_true
        relative.append(float(np.linalg.norm(v_plan - v_true)))
    return {"normal_deg": normal_deg, "scale": scale, "relative_m": relative}
