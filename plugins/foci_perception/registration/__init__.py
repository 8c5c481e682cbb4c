"""The `registration` pose estimator: model-based 6-DoF pose from a single-view partial cloud: the classical
stand-in for the paper's
FoundationPose (which needs network weights that cannot be loaded here).

Pipeline, per object: the mesh surface is sampled once (cached; faces hidden inside overlapping
parts dropped) and both clouds are voxelised at the same size. Hypotheses: our own seeded RANSAC
over FPFH feature matches (reproducible), optionally Fast Global Registration, and a fixed spread
of rotations placed at the observed centroid (small objects give few, weak features). All of them
get a batched point-to-plane ICP on a coarse level and are scored; the best are also tried turned
by the rotations of their bounding box (a box with a hole looks like a cube but for the hole);
the best few are refined (point-to-plane ICP whose matches must agree in normal direction, or
open3d's Generalized ICP, then a point-to-plane pass kept where it scores clearly better) and
scored again. Plane hypotheses lay each large planar face of the model onto the dominant observed
planes in four quarter turns: of a mostly hidden object (a drawer inside its cabinet) one face
may be all that is seen, and the other hypotheses then never come near. Among refined poses that
score within a small margin, the most upright wins (a view that cannot tell them apart).

The score multiplies *fitness* (share of observed points on the mesh), *coverage* (share of the
mesh surface the camera would see, inside the image and not behind other observed objects, that
was observed) and 1 - *violation* (share of observed points the camera saw through where the pose
puts solid matter). Fitness alone cannot tell a small face slid over a large one from the right
pose; coverage and violation can. When the observation has point colours and the mesh vertex
colours of at least two distinguishable hues, the score is also multiplied by *colour agreement*
(share of observed inliers whose chromaticity class matches the nearest model point's): a peg is
geometrically a square prism, only its colours tell head from tail. `confidence` is that product.

Modules, one step each: `levels` (voxelised clouds), `model` (the mesh side, built once),
`colour`, `planes`, `hypotheses` (the starts), `icp` (alignment), `visibility` (what the camera
could see), `scoring`, and `estimator`, which runs them in order.
"""

from .estimator import RegistrationEstimator

__all__ = ["RegistrationEstimator"]
