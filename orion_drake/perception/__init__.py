"""The open-world perception front-end shared by plan generation and the
policy: objects (proposals, masks), tracking (keypoints with visibility), hands
(contact point, grip)."""
