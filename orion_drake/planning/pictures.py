"""Pictures of a plan: the velocity signal with the keyframes, and one image
per keyframe with the object masks, keypoints, contact edges and the hand's
contact point."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from orion_drake.oog import ManipulationPlan
from orion_drake.planning.build_plan import PlanArtifacts

_PALETTE = [(230, 25, 75), (60, 180, 75), (0, 130, 200), (245, 130, 48), (145, 30, 180),
            (70, 240, 240), (240, 50, 230), (210, 245, 60)]


def velocity_figure(plan: ManipulationPlan, art: PlanArtifacts, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.arange(len(art.signal)) / plan.fps
    fig, ax = plt.subplots(figsize=(8, 3.2), dpi=110)
    ids = {k: f"o{i}" for i, k in enumerate(art.relevant)}
    for k in range(art.signal.shape[1]):
        if k in ids:
            ax.plot(t, art.signal[:, k], lw=1.6, label=ids[k], color=np.array(_PALETTE[art.relevant.index(k) % 8]) / 255)
        else:
            ax.plot(t, art.signal[:, k], lw=0.8, color="0.7", label="distractor" if k == 0 or
                    all(j in ids for j in range(k)) else None)
    for f in plan.keyframes:
        ax.axvline(f / plan.fps, color="k", ls="--", lw=1)
        ax.text(f / plan.fps, ax.get_ylim()[1] * 0.95, f" {f}", fontsize=8, va="top")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("mean keypoint speed (" + ("m/s" if plan.has_depth else "px/s") + ")")
    ax.set_title("keypoint velocity and keyframes (KernelCPD, rbf)")
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp)
    plt.close(fig)
    tmp.replace(path)
    return path


def keyframe_image(plan: ManipulationPlan, art: PlanArtifacts, l: int) -> np.ndarray:
    g = plan.oogs[l]
    img = art.demo.rgb(g.frame).astype(np.float32)
    K = plan.K
    X_CW = np.linalg.inv(plan.X_WC)
    centres = {}
    for i, node in enumerate(g.objects):
        colour = np.array(_PALETTE[i % 8], np.float32)
        if plan.has_depth and len(node.points_W):
            p_C = node.points_W @ X_CW[:3, :3].T + X_CW[:3, 3]
            uv = (p_C[:, :2] / p_C[:, 2:3]) * [K[0, 0], K[1, 1]] + [K[0, 2], K[1, 2]]
        else:
            uv = node.uv if node.uv is not None else np.zeros((0, 2))
        mask = np.zeros(img.shape[:2], np.uint8)
        ok = (uv[:, 0] >= 0) & (uv[:, 0] < img.shape[1]) & (uv[:, 1] >= 0) & (uv[:, 1] < img.shape[0])
        mask[uv[ok, 1].astype(int), uv[ok, 0].astype(int)] = 1
        mask = cv2.dilate(mask, np.ones((5, 5), np.uint8)) > 0
        img[mask] = 0.55 * img[mask] + 0.45 * colour
        if ok.any():
            centres[node.id] = uv[ok].mean(axis=0)
    img = np.clip(img, 0, 255).astype(np.uint8)
    for i, pn in enumerate(g.points):
        for (u, v), seen in zip(pn.uv[0], pn.visible[0]):
            cv2.circle(img, (int(u), int(v)), 3, (40, 220, 40) if seen else (230, 30, 30), -1)
    for a, b in g.object_contacts:
        if a in centres and b in centres:
            pa, pb = centres[a].astype(int), centres[b].astype(int)
            cv2.line(img, tuple(pa), tuple(pb), (255, 255, 0), 2, cv2.LINE_AA)
            mid = ((pa + pb) // 2).tolist()
            cv2.putText(img, "contact", tuple(mid), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 0), 1, cv2.LINE_AA)
    for oid, c in centres.items():
        name = next((n.name for n in g.objects if n.id == oid), None)
        cv2.putText(img, oid + (f" {name}" if name else ""), (int(c[0]) + 8, int(c[1])),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.55, (255, 255, 255), 2, cv2.LINE_AA)
    if g.grasp.contact_uv is not None:
        u, v = g.grasp.contact_uv.astype(int)
        cv2.drawMarker(img, (int(u), int(v)), (255, 220, 0), cv2.MARKER_STAR, 16, 2)
    label = f"keyframe {l}: frame {g.frame}, grip {'closed' if g.grasp.closed else 'open'}"
    cv2.putText(img, label, (10, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.65, (255, 255, 255), 2, cv2.LINE_AA)
    return img


def write_pictures(plan: ManipulationPlan, art: PlanArtifacts, folder: Path) -> list[Path]:
    from orion_drake.files import write_png

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = [velocity_figure(plan, art, folder / "velocity.png")]
    for l in range(len(plan.oogs)):
        path = folder / f"keyframe_{l:02d}.png"
        write_png(path, keyframe_image(plan, art, l))
        paths.append(path)
    return paths
